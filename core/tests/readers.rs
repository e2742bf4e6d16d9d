//! The model readers on the bundled sample, and round trips through our own writers.

use comvs_core::testing as common;

use comvs_core::geometry;
use comvs_core::scene::{Capture, ModelFormat, colmap_binary, colmap_text, nerfstudio};

#[test]
fn reads_the_bundled_sample() {
    let cap = Capture::open(common::sample()).unwrap();
    assert_eq!(cap.format, ModelFormat::ColmapText);
    assert_eq!(cap.cameras.len(), 1);
    assert_eq!(cap.images.len(), 13);
    assert_eq!(cap.points.len(), 5387);
    assert_eq!((cap.cameras[0].width, cap.cameras[0].height), (256, 192));
    // Every sparse point projects inside each image that observes it.
    for p in &cap.points {
        for &v in &p.views {
            let g = cap.view_geometry(v as usize, 1600);
            let (px, depth) = g.project(p.xyz).expect("in front");
            assert!(
                depth > 0.0 && g.contains(px),
                "point {:?} outside view {v}",
                p.xyz
            );
        }
    }
}

#[test]
fn text_binary_text_round_trip_is_lossless() {
    let src = common::sample().join("sparse/0");
    let (text, problems) = colmap_text::read_model(&src);
    assert!(problems.is_empty(), "{problems:?}");
    let dir = tempfile::tempdir().unwrap();
    colmap_binary::write_model(&dir.path().join("bin"), &text).unwrap();
    let (binary, problems) = colmap_binary::read_model(&dir.path().join("bin"));
    assert!(problems.is_empty(), "{problems:?}");
    assert!(binary.same_data(&text));
    colmap_text::write_model(&dir.path().join("txt"), &binary).unwrap();
    let (again, problems) = colmap_text::read_model(&dir.path().join("txt"));
    assert!(problems.is_empty(), "{problems:?}");
    assert!(again.same_data(&text));
}

#[test]
fn binary_capture_opens_like_the_text_one() {
    let dir = common::copy_capture(&common::sample());
    let sparse = dir.path().join("sparse/0");
    let (model, _) = colmap_text::read_model(&sparse);
    for f in ["cameras.txt", "images.txt", "points3D.txt"] {
        std::fs::remove_file(sparse.join(f)).unwrap();
    }
    colmap_binary::write_model(&sparse, &model).unwrap();
    let bin = Capture::open(dir.path()).unwrap();
    let txt = Capture::open(common::sample()).unwrap();
    assert_eq!(bin.format, ModelFormat::ColmapBinary);
    assert_eq!(bin.images.len(), txt.images.len());
    assert_eq!(bin.points.len(), txt.points.len());
    for (a, b) in bin.images.iter().zip(&txt.images) {
        assert_eq!(a.pose, b.pose);
    }
}

#[test]
fn truncated_binary_model_names_the_record() {
    let dir = common::copy_capture(&common::sample());
    let sparse = dir.path().join("sparse/0");
    let (model, _) = colmap_text::read_model(&sparse);
    std::fs::remove_file(sparse.join("images.txt")).unwrap();
    std::fs::remove_file(sparse.join("cameras.txt")).unwrap();
    std::fs::remove_file(sparse.join("points3D.txt")).unwrap();
    colmap_binary::write_model(&sparse, &model).unwrap();
    let bytes = std::fs::read(sparse.join("images.bin")).unwrap();
    std::fs::write(sparse.join("images.bin"), &bytes[..bytes.len() / 2]).unwrap();
    let err = Capture::open(dir.path()).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("images.bin (record"), "{text}");
    assert!(text.contains("truncated"), "{text}");
}

#[test]
fn transforms_json_gives_the_same_poses_as_colmap() {
    let dir = common::copy_capture(&common::sample());
    let (model, _) = colmap_text::read_model(&dir.path().join("sparse/0"));
    nerfstudio::write_transforms(&dir.path().join("transforms.json"), &model).unwrap();
    std::fs::remove_dir_all(dir.path().join("sparse")).unwrap();
    let ns = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let colmap = Capture::open(common::sample()).unwrap();
    assert_eq!(ns.format, ModelFormat::Nerfstudio);
    assert_eq!(ns.images.len(), colmap.images.len());
    assert!(ns.points.is_empty());
    for (a, b) in ns.images.iter().zip(&colmap.images) {
        assert_eq!(a.name, format!("images/{}", b.name));
        for r in 0..3 {
            for c in 0..3 {
                assert!((a.pose.rotation[r][c] - b.pose.rotation[r][c]).abs() < 1e-9);
            }
        }
        assert!(geometry::distance(a.pose.centre(), b.pose.centre()) < 1e-9);
    }
    let k = ns.camera_of(0).intrinsics().0;
    assert_eq!(k, colmap.camera_of(0).intrinsics().0);
}

#[test]
fn transforms_json_applied_transform_is_undone() {
    let dir = common::copy_capture(&common::sample());
    let (model, _) = colmap_text::read_model(&dir.path().join("sparse/0"));
    let path = dir.path().join("transforms.json");
    nerfstudio::write_transforms(&path, &model).unwrap();
    std::fs::remove_dir_all(dir.path().join("sparse")).unwrap();
    // Re-axe the world as ns-process-data does (swap x/y, negate z) and record it.
    let a = [
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0],
    ];
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for f in doc["frames"].as_array_mut().unwrap() {
        let m: Vec<Vec<f64>> = serde_json::from_value(f["transform_matrix"].clone()).unwrap();
        let mut out = m.clone();
        for r in 0..3 {
            for c in 0..4 {
                out[r][c] = (0..3).map(|k| a[r][k] * m[k][c]).sum::<f64>()
                    + if c == 3 { a[r][3] } else { 0.0 };
            }
        }
        f["transform_matrix"] = serde_json::json!(out);
    }
    doc["applied_transform"] = serde_json::json!(a);
    std::fs::write(&path, serde_json::to_string(&doc).unwrap()).unwrap();
    let ns = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let colmap = Capture::open(common::sample()).unwrap();
    for (a, b) in ns.images.iter().zip(&colmap.images) {
        assert!(geometry::distance(a.pose.centre(), b.pose.centre()) < 1e-9);
    }
}

#[test]
fn loading_resizes_and_scales_intrinsics() {
    let cap = Capture::open(common::sample()).unwrap();
    let full = cap.load_view(0, 1600).unwrap();
    assert_eq!((full.geometry.width, full.geometry.height), (256, 192));
    assert_eq!(full.rgb.len(), 256 * 192 * 3);
    assert_eq!(full.mask.as_ref().map(Vec::len), Some(256 * 192));
    let small = cap.load_view(0, 128).unwrap();
    assert_eq!((small.geometry.width, small.geometry.height), (128, 96));
    assert_eq!(small.rgb.len(), 128 * 96 * 3);
    let (k, ks) = (full.geometry.intrinsics, small.geometry.intrinsics);
    assert!((ks.fx - k.fx / 2.0).abs() < 1e-9 && (ks.cx - k.cx / 2.0).abs() < 1e-9);
    // The downscaled image is the average of the full one: compare mean intensity.
    let mean = |v: &[u8]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    assert!((mean(&full.rgb) - mean(&small.rgb)).abs() < 1.0);
    // At 2:1 the box filter is the 2×2 block mean: each small pixel within rounding of it.
    for y in 0..96 {
        for x in 0..128 {
            for c in 0..3 {
                let at = |xx: usize, yy: usize| full.rgb[(yy * 256 + xx) * 3 + c] as f64;
                let block = (at(2 * x, 2 * y)
                    + at(2 * x + 1, 2 * y)
                    + at(2 * x, 2 * y + 1)
                    + at(2 * x + 1, 2 * y + 1))
                    / 4.0;
                let got = small.rgb[(y * 128 + x) * 3 + c] as f64;
                assert!(
                    (got - block).abs() <= 1.0,
                    "pixel ({x}, {y}) {c}: {got} vs {block}"
                );
            }
        }
    }
}

#[test]
fn distorted_camera_is_undistorted_on_load() {
    let dir = common::copy_capture(&common::sample());
    let cams = dir.path().join("sparse/0/cameras.txt");
    let line = common::line_of_id(&cams, "1");
    common::edit_line(&cams, line, |l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        format!(
            "1 OPENCV {} {} {} {} {} {} 0.05 0.01 0.001 0.0",
            f[2], f[3], f[4], f[5], f[6], f[7]
        )
    });
    std::fs::remove_dir_all(dir.path().join("masks")).unwrap();
    let cap = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert!(!cap.distortion_of(0).is_none());
    let view = cap.load_view(0, 1600).unwrap();
    let mask = view.mask.unwrap();
    // Pincushion distortion (k1 > 0) pushes the corners' sources outside the image: masked.
    let (w, h) = (view.geometry.width as usize, view.geometry.height as usize);
    assert_eq!(mask[0], 0);
    assert_eq!(mask[w * h - 1], 0);
    assert_eq!(mask[(h / 2) * w + w / 2], 255);
    assert!(mask.iter().filter(|&&m| m == 255).count() > mask.len() * 3 / 4);
}

/// The sample as transforms.json, edited by `edit` (top level, frames), then opened.
fn transforms_variant(
    edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>, &mut [serde_json::Value]),
) -> (
    tempfile::TempDir,
    Result<Capture, comvs_core::scene::CaptureErrors>,
) {
    let dir = common::copy_capture(&common::sample());
    let (model, _) = colmap_text::read_model(&dir.path().join("sparse/0"));
    let path = dir.path().join("transforms.json");
    nerfstudio::write_transforms(&path, &model).unwrap();
    std::fs::remove_dir_all(dir.path().join("sparse")).unwrap();
    let mut doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let mut frames = doc["frames"].as_array().unwrap().clone();
    let top = doc.as_object_mut().unwrap();
    edit(top, &mut frames);
    top.insert("frames".into(), serde_json::Value::Array(frames));
    std::fs::write(&path, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    let capture = Capture::open(dir.path());
    (dir, capture)
}

const INTRINSIC_KEYS: [&str; 11] = [
    "fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "k3", "p1", "p2",
];

/// instant-ngp and the Blender synthetic sets: only `camera_angle_x`, no w/h (the image's
/// size), no cx/cy (the centre), `file_path` without the extension (interop issue, found 3).
#[test]
fn transforms_json_with_camera_angle_x_only() {
    let colmap = Capture::open(common::sample()).unwrap();
    let (k, _) = colmap.camera_of(0).intrinsics();
    let (w, h) = (colmap.camera_of(0).width, colmap.camera_of(0).height);
    let angle = 2.0 * (0.5 * w as f64 / k.fx).atan();
    let (_dir, ns) = transforms_variant(|top, frames| {
        top.insert("camera_angle_x".into(), angle.into());
        for f in frames.iter_mut() {
            let f = f.as_object_mut().unwrap();
            for key in INTRINSIC_KEYS {
                f.remove(key);
            }
            let p = f["file_path"].as_str().unwrap().trim_end_matches(".png");
            f.insert("file_path".into(), format!("./{p}").into());
        }
    });
    let ns = ns.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ns.images.len(), colmap.images.len());
    assert!(
        ns.images[0].name.ends_with("0000.png"),
        "{}",
        ns.images[0].name
    );
    let cam = ns.camera_of(0);
    assert_eq!((cam.width, cam.height), (w, h));
    let (kn, d) = cam.intrinsics();
    assert!(d.is_none());
    assert!((kn.fx - k.fx).abs() < 1e-9 && (kn.fy - k.fx).abs() < 1e-9);
    assert_eq!((kn.cx, kn.cy), (w as f64 / 2.0, h as f64 / 2.0));
}

/// ns-process-data writes top-level intrinsics with `w`/`h` as floats, may carry `k3`, and
/// `mask_path` per frame.
#[test]
fn transforms_json_float_sizes_k3_and_mask_path() {
    let colmap = Capture::open(common::sample()).unwrap();
    let (dir, ns) = transforms_variant(|top, frames| {
        let first = frames[0].as_object().unwrap().clone();
        for key in INTRINSIC_KEYS {
            if let Some(v) = first.get(key) {
                top.insert(key.into(), v.clone());
            }
        }
        top.insert("w".into(), (first["w"].as_f64().unwrap()).into());
        top.insert("h".into(), serde_json::json!(first["h"].as_f64().unwrap()));
        top.insert("k1".into(), (-0.01).into());
        top.insert("k3".into(), 0.005.into());
        top.insert("camera_model".into(), "OPENCV".into());
        for (i, f) in frames.iter_mut().enumerate() {
            let f = f.as_object_mut().unwrap();
            for key in INTRINSIC_KEYS {
                f.remove(key);
            }
            if i == 0 {
                f.insert("mask_path".into(), "./segmentation/a.png".into());
            }
        }
    });
    // The floats are 256.0, 192.0 in the file.
    let text = std::fs::read_to_string(dir.path().join("transforms.json")).unwrap();
    assert!(text.contains("256.0"), "{text}");
    let ns = ns.unwrap_err();
    // The mask the frame names is required: its absence is reported, naming it.
    assert!(ns.to_string().contains("segmentation/a.png"), "{ns}");
    std::fs::create_dir_all(dir.path().join("segmentation")).unwrap();
    std::fs::copy(
        dir.path().join("masks/0000.png"),
        dir.path().join("segmentation/a.png"),
    )
    .unwrap();
    let ns = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        ns.images[0].mask_path.as_deref(),
        Some(dir.path().join("segmentation/a.png").as_path())
    );
    let cam = ns.camera_of(0);
    assert_eq!(cam.model, comvs_core::scene::CameraModel::FullOpencv);
    let (k, d) = cam.intrinsics();
    assert_eq!(k, colmap.camera_of(0).intrinsics().0);
    assert_eq!((d.k1, d.k3, d.k4), (-0.01, 0.005, 0.0));
    assert_eq!(ns.cameras.len(), 1, "one shared camera");
}

#[test]
fn transforms_json_fisheye_and_simple_pinhole_models() {
    let (_dir, ns) = transforms_variant(|top, _| {
        top.insert("camera_model".into(), "OPENCV_FISHEYE".into());
        top.insert("k4".into(), 0.001.into());
    });
    let ns = ns.unwrap_or_else(|e| panic!("{e}"));
    let cam = ns.camera_of(0);
    assert_eq!(cam.model, comvs_core::scene::CameraModel::OpencvFisheye);
    assert!(cam.intrinsics().1.fisheye && cam.intrinsics().1.k4 == 0.001);
    // instant-ngp marks fisheye cameras with is_fisheye instead of a camera_model.
    let (_dir, ns) = transforms_variant(|top, _| {
        top.remove("camera_model");
        top.insert("is_fisheye".into(), true.into());
        top.insert("k4".into(), 0.001.into());
    });
    let ns = ns.unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        ns.camera_of(0).model,
        comvs_core::scene::CameraModel::OpencvFisheye
    );
    let (_dir, ns) = transforms_variant(|top, _| {
        top.remove("camera_model");
        top.insert("is_fisheye".into(), "yes".into());
    });
    assert!(ns.unwrap_err().to_string().contains("is_fisheye"));
    let (_dir, ns) = transforms_variant(|top, _| {
        top.insert("camera_model".into(), "SIMPLE_PINHOLE".into());
    });
    assert!(ns.is_ok());
    // k4 is the fisheye's; a perspective camera with it is refused once, naming the key.
    let (_dir, ns) = transforms_variant(|top, _| {
        top.insert("k4".into(), 0.001.into());
    });
    let e = ns.unwrap_err();
    assert_eq!(e.problems.len(), 1, "{e}");
    assert!(e.to_string().contains("k4"), "{e}");
}

/// A bad top-level key is one problem naming the key (and the first frame that used it), not
/// one per frame followed by "empty capture" and one line per image.
#[test]
fn transforms_json_bad_top_level_key_is_reported_once() {
    let (_dir, ns) = transforms_variant(|top, frames| {
        top.insert("fl_x".into(), "wide".into());
        for f in frames.iter_mut() {
            f.as_object_mut().unwrap().remove("fl_x");
        }
    });
    let e = ns.unwrap_err();
    assert_eq!(e.problems.len(), 1, "{e}");
    let text = e.to_string();
    assert!(
        text.contains("fl_x") && text.contains("frames[0]"),
        "{text}"
    );
    // A per-frame problem names the frame.
    let (_dir, ns) = transforms_variant(|_, frames| {
        frames[3]
            .as_object_mut()
            .unwrap()
            .insert("w".into(), 12.5.into());
    });
    let e = ns.unwrap_err();
    assert_eq!(e.problems.len(), 1, "{e}");
    assert!(e.to_string().contains("frames[3].w"), "{e}");
}

/// The up direction used to orient exported meshes: an orbit's camera up vectors; a nadir
/// flight's opposite viewing direction, whatever the heading.
#[test]
fn up_direction_of_orbits_and_nadir_flights() {
    let mut capture = Capture::open(common::sample()).unwrap();
    let up = capture.up_direction().expect("the sample's cameras agree");
    let mean_up = capture
        .images
        .iter()
        .map(|i| geometry::scale(i.pose.rotation[1], -1.0))
        .fold([0.0; 3], geometry::add);
    assert!(geometry::dot(up, geometry::normalize(mean_up)) > 0.9);
    // Nadir: every camera looks down −Z (camera z = world −Z), headings all the same.
    for im in &mut capture.images {
        let c = [im.pose.centre()[0], im.pose.centre()[1], 10.0];
        let r = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        im.pose.rotation = r;
        im.pose.translation = geometry::scale(geometry::mat_vec(&r, c), -1.0);
    }
    assert_eq!(capture.up_direction(), Some([0.0, 0.0, 1.0]));
}

/// 16-bit PNGs and CMYK JPEGs (written by Pillow: `Image.convert("CMYK").save(…, quality=95)`
/// of the sample's 0008.png) load as 8-bit RGB, like the 8-bit originals.
#[test]
fn sixteen_bit_png_and_cmyk_jpeg_load_as_rgb8() {
    let dir = common::copy_capture(&common::sample());
    let original = Capture::open(common::sample()).unwrap();
    let index = |c: &Capture, name: &str| c.images.iter().position(|i| i.name == name).unwrap();
    // 0004 as RGB 16-bit (v · 257, exact in both directions).
    let rgb8 = image::open(dir.path().join("images/0004.png"))
        .unwrap()
        .to_rgb8();
    let rgb16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_fn(
        rgb8.width(),
        rgb8.height(),
        |x, y| image::Rgb(rgb8.get_pixel(x, y).0.map(|v| v as u16 * 257)),
    );
    rgb16.save(dir.path().join("images/0004.png")).unwrap();
    // 0008 as a CMYK JPEG (the name keeps .png: the format is read from the content).
    std::fs::copy(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/0008-cmyk.jpg"),
        dir.path().join("images/0008.png"),
    )
    .unwrap();
    let capture = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    let a = capture.load_view(index(&capture, "0004.png"), 256).unwrap();
    let b = original
        .load_view(index(&original, "0004.png"), 256)
        .unwrap();
    assert_eq!(a.rgb, b.rgb);
    let a = capture.load_view(index(&capture, "0008.png"), 256).unwrap();
    let b = original
        .load_view(index(&original, "0008.png"), 256)
        .unwrap();
    let mean_abs = a
        .rgb
        .iter()
        .zip(&b.rgb)
        .map(|(&x, &y)| (x as f64 - y as f64).abs())
        .sum::<f64>()
        / a.rgb.len() as f64;
    assert!(
        mean_abs < 6.0,
        "CMYK JPEG differs by {mean_abs:.2} per channel"
    );
}

/// Fuzzing (fuzz/, colmap_binary): a list count is checked against the bytes its elements
/// take (24 per 2D point, 8 per track element), not one byte each, before the list is
/// allocated. The shape of the input found: one record whose count the rest of the file could
/// hold at a byte per element (70 MB of zeros made a 2.2 GB allocation).
#[test]
fn binary_list_counts_are_checked_against_their_element_size() {
    let dir = tempfile::tempdir().unwrap();
    let mut images = Vec::new();
    images.extend(1u64.to_le_bytes()); // num_reg_images
    images.extend(1i32.to_le_bytes()); // IMAGE_ID
    for v in [1.0f64, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] {
        images.extend(v.to_le_bytes()); // QVEC, TVEC
    }
    images.extend(1i32.to_le_bytes()); // CAMERA_ID
    images.extend(b"a.png\0");
    images.extend(100u64.to_le_bytes()); // num_points2D: 100 points need 2400 bytes
    images.extend([0u8; 100]);
    std::fs::write(dir.path().join("images.bin"), &images).unwrap();
    let mut points = Vec::new();
    points.extend(1u64.to_le_bytes()); // num_points3D
    points.extend(7u64.to_le_bytes()); // POINT3D_ID
    for v in [0.0f64, 0.0, 0.0] {
        points.extend(v.to_le_bytes());
    }
    points.extend([1u8, 2, 3]);
    points.extend(0.5f64.to_le_bytes());
    points.extend(64u64.to_le_bytes()); // track_length: 64 elements need 512 bytes
    points.extend([0u8; 64]);
    std::fs::write(dir.path().join("points3D.bin"), &points).unwrap();

    let (model, problems) = colmap_binary::read_model(dir.path());
    assert!(model.images.is_empty() && model.points.is_empty());
    let text: Vec<String> = problems.iter().map(ToString::to_string).collect();
    for (file, field) in [
        ("images.bin", "num_points2D"),
        ("points3D.bin", "track_length"),
    ] {
        assert!(
            text.iter()
                .any(|t| t.contains(&format!("{file} (record 0)"))
                    && t.contains(&format!("field {field}: count"))
                    && t.contains("exceeds the file size")),
            "{file} {field}: {text:#?}"
        );
    }
}
