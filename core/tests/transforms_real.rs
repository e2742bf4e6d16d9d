//! transforms.json files written by the real tools (core/tests/fixtures/transforms/, each with
//! its PROVENANCE.md): nerfstudio 1.1.5's `colmap_to_json` and `ns-process-data`, instant-ngp's
//! `colmap2nerf.py`, both run on the bundled sample's COLMAP model, and the NeRF synthetic
//! (Blender) `lego/transforms_train.json`. Read as users hand them over, they must give the
//! cameras the COLMAP model has.

use std::path::Path;

use comvs_core::geometry::{self, Mat3};
use comvs_core::scene::{Capture, Distortion, ImageCheck, ModelFormat};
use comvs_core::testing;

fn fixture(name: &str) -> std::path::PathBuf {
    testing::repo_root()
        .join("core/tests/fixtures/transforms")
        .join(name)
}

/// A capture folder holding `json` as transforms.json and the sample's images under the
/// names `name_of` gives (None: the image's own name).
fn lay_out(json: &Path, name_of: impl Fn(usize, &str) -> String) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(json, dir.path().join("transforms.json")).unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(testing::sample().join("images"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    for (i, n) in names.iter().enumerate() {
        std::fs::copy(
            testing::sample().join("images").join(n),
            images.join(name_of(i, n)),
        )
        .unwrap();
    }
    dir
}

fn sample() -> Capture {
    Capture::open(testing::sample()).unwrap()
}

/// The sample's image `name` (e.g. "0012.png").
fn colmap_image<'a>(colmap: &'a Capture, name: &str) -> &'a comvs_core::scene::CaptureImage {
    colmap
        .images
        .iter()
        .find(|i| i.name == name)
        .unwrap_or_else(|| panic!("no {name} in the sample"))
}

fn max_difference(a: &Mat3, b: &Mat3) -> f64 {
    (0..3)
        .flat_map(|r| (0..3).map(move |c| (a[r][c] - b[r][c]).abs()))
        .fold(0.0, f64::max)
}

/// Same intrinsics as the sample's one PINHOLE camera.
fn assert_sample_intrinsics(cap: &Capture) {
    let want = sample().camera_of(0).intrinsics().0;
    for i in 0..cap.images.len() {
        let cam = cap.camera_of(i);
        assert_eq!((cam.width, cam.height), (256, 192));
        let k = cam.intrinsics().0;
        let (a, b) = (
            [k.fx, k.fy, k.cx, k.cy],
            [want.fx, want.fy, want.cx, want.cy],
        );
        for (a, b) in a.iter().zip(&b) {
            assert!((a - b).abs() < 1e-9, "{k:?} vs {want:?}");
        }
        assert_eq!(cap.distortion_of(i), Distortion::NONE);
    }
}

/// nerfstudio's transforms.json records its re-axing of the COLMAP world in
/// `applied_transform`; undoing it gives COLMAP's poses exactly. Its frames follow
/// images.bin's order (0048 first here), not sorted.
#[test]
fn nerfstudio_colmap_to_json_gives_the_colmap_poses() {
    let dir = lay_out(&fixture("nerfstudio/transforms.json"), |_, n| n.to_owned());
    let ns = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ns.format, ModelFormat::Nerfstudio);
    assert_eq!(ns.images.len(), 13);
    assert!(ns.unused_images.is_empty());
    assert_eq!(ns.images[0].name, "images/0048.png");
    assert_sample_intrinsics(&ns);
    let colmap = sample();
    for img in &ns.images {
        let want = colmap_image(&colmap, img.name.trim_start_matches("images/"));
        let dr = max_difference(&img.pose.rotation, &want.pose.rotation);
        let dc = geometry::distance(img.pose.centre(), want.pose.centre());
        assert!(
            dr < 1e-6 && dc < 1e-6,
            "{}: ΔR {dr:.1e}, Δc {dc:.1e}",
            img.name
        );
    }
}

/// `ns-process-data images --skip-colmap` renames the images frame_00001.png… in sorted
/// order; the poses follow the files.
#[test]
fn ns_process_data_renamed_frames_keep_their_poses() {
    let dir = lay_out(
        &fixture("nerfstudio/ns-process-data/transforms.json"),
        |i, _| format!("frame_{:05}.png", i + 1),
    );
    let ns = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ns.images.len(), 13);
    let colmap = sample();
    for img in &ns.images {
        let n: usize = img.name["images/frame_".len()..]
            .trim_end_matches(".png")
            .parse()
            .unwrap();
        let want = colmap_image(&colmap, &format!("{:04}.png", 4 * (n - 1)));
        let dc = geometry::distance(img.pose.centre(), want.pose.centre());
        assert!(dc < 1e-6, "{}: Δc {dc:.1e}", img.name);
    }
}

/// instant-ngp's colmap2nerf.py moves the world (centred on the cameras' focus, rotated so
/// the mean up is +Z, scaled so the cameras sit 4 from the origin) and writes w/h as floats,
/// distortion as integer 0 and no camera_model. The cameras are the COLMAP ones up to that
/// similarity: same relative rotations, centres related by one scale.
#[test]
fn instant_ngp_colmap2nerf_gives_the_colmap_cameras_up_to_a_similarity() {
    let dir = lay_out(&fixture("instant-ngp/transforms.json"), |_, n| n.to_owned());
    let ngp = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ngp.images.len(), 13);
    assert_sample_intrinsics(&ngp);
    let colmap = sample();
    let want: Vec<_> = ngp
        .images
        .iter()
        .map(|i| colmap_image(&colmap, i.name.trim_start_matches("images/")))
        .collect();
    let relative = |a: &Mat3, b: &Mat3| geometry::mat_mul(a, &geometry::transpose(b));
    let dist = |a: &comvs_core::scene::CaptureImage, b: &comvs_core::scene::CaptureImage| {
        geometry::distance(a.pose.centre(), b.pose.centre())
    };
    let scale = dist(&ngp.images[0], &ngp.images[1]) / dist(want[0], want[1]);
    for i in 0..ngp.images.len() {
        let r = ngp.images[i].pose.centre();
        assert!(((r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() - 4.0).abs() < 0.5);
        for j in 0..i {
            let (a, b) = (&ngp.images[i].pose.rotation, &ngp.images[j].pose.rotation);
            let (c, d) = (&want[i].pose.rotation, &want[j].pose.rotation);
            let dr = max_difference(&relative(a, b), &relative(c, d));
            assert!(
                dr < 1e-6,
                "{} vs {}: ΔR {dr:.1e}",
                ngp.images[i].name,
                ngp.images[j].name
            );
            let ratio = dist(&ngp.images[i], &ngp.images[j]) / dist(want[i], want[j]);
            assert!(
                (ratio / scale - 1.0).abs() < 1e-6,
                "scale {ratio} vs {scale}"
            );
        }
    }
}

/// The NeRF synthetic lego set: only `camera_angle_x`, no w/h (the 800×800 files give them),
/// `file_path` without extension; its cameras orbit the origin at radius 4.03, looking at it.
#[test]
fn blender_synthetic_lego_transforms_train() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(
        fixture("blender-synthetic/transforms_train.json"),
        dir.path().join("transforms.json"),
    )
    .unwrap();
    std::fs::create_dir_all(dir.path().join("train")).unwrap();
    for i in 0..100 {
        std::fs::write(
            dir.path().join(format!("train/r_{i}.png")),
            testing::png_header_only(800, 800),
        )
        .unwrap();
    }
    let cap = Capture::open_with(dir.path(), ImageCheck::Header).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cap.images.len(), 100);
    assert_eq!(cap.images[0].name, "train/r_0.png");
    let focal = 0.5 * 800.0 / (0.5f64 * 0.6911112070083618).tan();
    for (i, img) in cap.images.iter().enumerate() {
        let cam = cap.camera_of(i);
        assert_eq!((cam.width, cam.height), (800, 800));
        let k = cam.intrinsics().0;
        assert!(
            (k.fx - focal).abs() < 1e-6 && (k.fy - focal).abs() < 1e-6,
            "{k:?}"
        );
        assert!(
            (k.cx - 400.0).abs() < 1e-9 && (k.cy - 400.0).abs() < 1e-9,
            "{k:?}"
        );
        let c = img.pose.centre();
        let radius = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        assert!(
            (radius - 4.0311).abs() < 1e-3,
            "{}: radius {radius}",
            img.name
        );
        // OpenCV camera: +Z looks forward, at the object at the origin.
        let g = cap.view_geometry(i, 800);
        let (px, depth) = g.project([0.0, 0.0, 0.0]).expect("origin in front");
        assert!((depth - radius).abs() < 1e-6, "{}: depth {depth}", img.name);
        assert!(
            (px[0] - 400.0).abs() < 2.0 && (px[1] - 400.0).abs() < 2.0,
            "{px:?}"
        );
    }
}
