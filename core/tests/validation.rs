//! One test per validation case: each corrupts a copy of the bundled sample and checks that the
//! problem is reported with its file, line or id, and field. The last test corrupts several
//! things at once and expects every one of them.

use comvs_core::testing as common;

use std::path::Path;

use comvs_core::scene::problem::{IdKind, Position};
use comvs_core::scene::{Capture, CaptureProblem};

fn problems(dir: &Path) -> Vec<CaptureProblem> {
    match Capture::open(dir) {
        Ok(_) => panic!("capture at {} was accepted", dir.display()),
        Err(e) => e.problems,
    }
}

fn images_txt(dir: &Path) -> std::path::PathBuf {
    dir.join("sparse/0/images.txt")
}

/// Replaces whitespace field `k` (0-based) of the data line starting with `id`.
fn set_field(path: &Path, id: &str, k: usize, value: &str) -> usize {
    let line = common::line_of_id(path, id);
    common::edit_line(path, line, |l| {
        let mut f: Vec<String> = l.split_whitespace().map(str::to_owned).collect();
        f[k] = value.to_owned();
        f.join(" ")
    });
    line
}

#[test]
fn sample_is_valid() {
    let cap = Capture::open(common::sample()).unwrap();
    assert_eq!(cap.images.len(), 13);
    assert!(cap.images.iter().all(|i| i.mask_path.is_some()));
}

#[test]
fn missing_image_file() {
    let dir = common::copy_capture(&common::sample());
    std::fs::remove_file(dir.path().join("images/0004.png")).unwrap();
    let p = problems(dir.path());
    assert_eq!(p.len(), 1, "{p:?}");
    let CaptureProblem::MissingImageFile { at, image_id, path } = &p[0] else {
        panic!("{p:?}")
    };
    assert!(at.file.ends_with("images.txt"));
    assert_eq!(*image_id, 5);
    assert!(path.ends_with("images/0004.png"));
    assert!(p[0].to_string().contains("field NAME"));
}

#[test]
fn an_image_the_model_does_not_name_is_skipped() {
    let dir = common::copy_capture(&common::sample());
    std::fs::copy(
        dir.path().join("images/0000.png"),
        dir.path().join("images/extra.png"),
    )
    .unwrap();
    // COLMAP leaves unregistered images out of the model: skipped and listed, not an error
    // (interop issue, found 2).
    let capture = Capture::open(dir.path()).unwrap();
    assert_eq!(capture.images.len(), 13);
    assert!(capture.images.iter().all(|i| i.name != "extra.png"));
    assert_eq!(
        capture.unused_images,
        vec![dir.path().join("images/extra.png")]
    );
    assert!(!capture.input_files().iter().any(|f| f.contains("extra")));
}

/// The same with a model COLMAP wrote without two of the images (`colmap image_deleter`, as
/// a reconstruction that failed to register them leaves it); skipped without `colmap`.
#[test]
fn images_colmap_left_out_of_its_model_are_skipped() {
    let dir = common::copy_capture(&common::sample());
    let sparse = dir.path().join("sparse/0");
    let names = dir.path().join("delete.txt");
    std::fs::write(&names, "0012.png\n0036.png\n").unwrap();
    let out = dir.path().join("model");
    std::fs::create_dir_all(&out).unwrap();
    let deleted = comvs_core::testing::run_colmap([
        "image_deleter".as_ref(),
        "--input_path".as_ref(),
        sparse.as_os_str(),
        "--output_path".as_ref(),
        out.as_os_str(),
        "--image_names_path".as_ref(),
        names.as_os_str(),
    ]);
    if deleted.is_none() {
        return;
    }
    std::fs::remove_dir_all(&sparse).unwrap();
    std::fs::rename(&out, &sparse).unwrap();
    std::fs::remove_file(&names).unwrap();
    let capture = Capture::open(dir.path()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(capture.images.len(), 11);
    assert_eq!(
        capture.unused_images,
        vec![
            dir.path().join("images/0012.png"),
            dir.path().join("images/0036.png")
        ]
    );
}

#[test]
fn truncated_image() {
    let dir = common::copy_capture(&common::sample());
    let f = dir.path().join("images/0008.png");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::UnreadableImage { path, .. }] if path.ends_with("0008.png")),
        "{p:?}"
    );
}

#[test]
fn unreadable_image() {
    let dir = common::copy_capture(&common::sample());
    std::fs::write(dir.path().join("images/0008.png"), b"not an image at all").unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::UnreadableImage { .. }]),
        "{p:?}"
    );
}

#[test]
fn image_size_differs_from_camera() {
    let dir = common::copy_capture(&common::sample());
    let f = dir.path().join("images/0012.png");
    image::open(&f)
        .unwrap()
        .resize_exact(100, 80, image::imageops::FilterType::Nearest)
        .save(&f)
        .unwrap();
    let p = problems(dir.path());
    let [
        CaptureProblem::ImageSizeMismatch {
            image_size,
            camera_size,
            camera_id,
            ..
        },
        rest @ ..,
    ] = &p[..]
    else {
        panic!("{p:?}")
    };
    assert_eq!(
        (*image_size, *camera_size, *camera_id),
        ((100, 80), (256, 192), 1)
    );
    // The mask no longer matches its image either.
    assert!(
        matches!(rest, [CaptureProblem::MaskSizeMismatch { .. }]),
        "{rest:?}"
    );
}

#[test]
fn non_finite_quaternion() {
    let dir = common::copy_capture(&common::sample());
    let line = set_field(&images_txt(dir.path()), "9", 1, "nan");
    let p = problems(dir.path());
    let [
        CaptureProblem::BadPose {
            at,
            image_id: 9,
            field,
            ..
        },
    ] = &p[..]
    else {
        panic!("{p:?}")
    };
    assert_eq!(at.position, Position::Line(line));
    assert!(field.contains("QW"));
}

#[test]
fn non_unit_quaternion() {
    let dir = common::copy_capture(&common::sample());
    set_field(&images_txt(dir.path()), "13", 1, "3.0");
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::BadPose { image_id: 13, message, .. }] if message.contains("norm")),
        "{p:?}"
    );
}

#[test]
fn non_finite_translation() {
    let dir = common::copy_capture(&common::sample());
    set_field(&images_txt(dir.path()), "17", 6, "inf");
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::BadPose { image_id: 17, field, .. }] if field.contains("TY")),
        "{p:?}"
    );
}

#[test]
fn non_positive_focal() {
    let dir = common::copy_capture(&common::sample());
    set_field(&dir.path().join("sparse/0/cameras.txt"), "1", 4, "-230.4");
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::BadIntrinsics { camera_id: 1, field, .. }] if field.contains("fx")),
        "{p:?}"
    );
}

#[test]
fn principal_point_far_outside() {
    let dir = common::copy_capture(&common::sample());
    set_field(&dir.path().join("sparse/0/cameras.txt"), "1", 6, "5000");
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::BadIntrinsics { field, .. }] if field.contains("cx")),
        "{p:?}"
    );
}

#[test]
fn duplicate_ids() {
    let dir = common::copy_capture(&common::sample());
    // Duplicate camera: append a second camera 1.
    let cams = dir.path().join("sparse/0/cameras.txt");
    let mut text = std::fs::read_to_string(&cams).unwrap();
    text.push_str("1 PINHOLE 256 192 230.4 230.4 128 96\n");
    std::fs::write(&cams, text).unwrap();
    // Duplicate image id: give image 21 the id 25.
    set_field(&images_txt(dir.path()), "21", 0, "25");
    // Duplicate point id: copy the last point line.
    let pts = dir.path().join("sparse/0/points3D.txt");
    let mut text = std::fs::read_to_string(&pts).unwrap();
    let last = text.lines().last().unwrap().to_owned();
    text.push_str(&last);
    text.push('\n');
    std::fs::write(&pts, text).unwrap();

    let p = problems(dir.path());
    let kinds: Vec<IdKind> = p
        .iter()
        .filter_map(|p| match p {
            CaptureProblem::DuplicateId { kind, .. } => Some(*kind),
            _ => None,
        })
        .collect();
    assert!(
        kinds.contains(&IdKind::Camera)
            && kinds.contains(&IdKind::Image)
            && kinds.contains(&IdKind::Point3D),
        "{p:?}"
    );
    let text: Vec<String> = p.iter().map(|p| p.to_string()).collect();
    assert!(
        text.iter().any(|t| t.contains("duplicate IMAGE_ID 25")),
        "{text:?}"
    );
}

#[test]
fn track_names_unknown_image() {
    let dir = common::copy_capture(&common::sample());
    let pts = dir.path().join("sparse/0/points3D.txt");
    let text = std::fs::read_to_string(&pts).unwrap();
    let (idx, line) = text
        .lines()
        .enumerate()
        .find(|(_, l)| !l.starts_with('#'))
        .unwrap();
    let point_id: u64 = line.split_whitespace().next().unwrap().parse().unwrap();
    common::edit_line(&pts, idx + 1, |l| format!("{l} 999 0"));
    let p = problems(dir.path());
    let [
        CaptureProblem::TrackUnknownImage {
            at,
            point_id: pid,
            image_id: 999,
            more_points: 0,
        },
    ] = &p[..]
    else {
        panic!("{p:?}")
    };
    assert_eq!(*pid, point_id);
    assert_eq!(at.position, Position::Line(idx + 1));
}

#[test]
fn unknown_camera() {
    let dir = common::copy_capture(&common::sample());
    set_field(&images_txt(dir.path()), "29", 8, "42");
    let p = problems(dir.path());
    assert!(
        matches!(
            &p[..],
            [CaptureProblem::UnknownCamera {
                image_id: 29,
                camera_id: 42,
                ..
            }]
        ),
        "{p:?}"
    );
}

#[test]
fn parse_error_names_line_and_field() {
    let dir = common::copy_capture(&common::sample());
    let line = set_field(&images_txt(dir.path()), "33", 5, "zero");
    let p = problems(dir.path());
    let CaptureProblem::Parse { at, field, .. } = &p[0] else {
        panic!("{p:?}")
    };
    assert_eq!(
        (at.position.clone(), field.as_str()),
        (Position::Line(line), "TX")
    );
    // The broken record still claims its file: it is not reported as an extra image.
    assert_eq!(p.len(), 1, "{p:?}");
}

#[test]
fn empty_capture() {
    let dir = tempfile::tempdir().unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::EmptyCapture { .. }]),
        "{p:?}"
    );
    let p = problems(&dir.path().join("does-not-exist"));
    assert!(
        matches!(&p[..], [CaptureProblem::EmptyCapture { reason, .. }] if reason.contains("not a directory"))
    );
    // A model with no images at all.
    std::fs::create_dir_all(dir.path().join("sparse/0")).unwrap();
    std::fs::create_dir_all(dir.path().join("images")).unwrap();
    std::fs::write(
        dir.path().join("sparse/0/cameras.txt"),
        "1 PINHOLE 10 10 5 5 5 5\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("sparse/0/images.txt"), "# nothing\n").unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::EmptyCapture { reason, .. }] if reason.contains("no images")),
        "{p:?}"
    );
}

#[test]
fn fewer_than_two_images() {
    let dir = common::copy_capture(&common::sample());
    let path = images_txt(dir.path());
    let text = std::fs::read_to_string(&path).unwrap();
    let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    std::fs::write(&path, format!("{}\n{}\n", data[0], data[1])).unwrap();
    let name = data[0].split_whitespace().last().unwrap().to_owned();
    for f in std::fs::read_dir(dir.path().join("images")).unwrap() {
        let f = f.unwrap();
        if f.file_name().to_str() != Some(name.as_str()) {
            std::fs::remove_file(f.path()).unwrap();
        }
    }
    std::fs::remove_file(dir.path().join("sparse/0/points3D.txt")).unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::TooFewImages { count: 1, .. }]),
        "{p:?}"
    );
}

#[test]
fn every_problem_is_reported_together() {
    let dir = common::copy_capture(&common::sample());
    std::fs::remove_file(dir.path().join("images/0004.png")).unwrap();
    let f = dir.path().join("images/0008.png");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 3]).unwrap();
    set_field(&images_txt(dir.path()), "17", 6, "nan");
    set_field(&dir.path().join("sparse/0/cameras.txt"), "1", 6, "-4000");
    let err = Capture::open(dir.path()).unwrap_err();
    let codes: Vec<&str> = err.problems.iter().map(|p| p.code()).collect();
    for code in [
        "missing_image_file",
        "unreadable_image",
        "bad_pose",
        "bad_intrinsics",
    ] {
        assert!(codes.contains(&code), "{code} missing from {codes:?}");
    }
    let text = err.to_string();
    assert!(
        text.starts_with(&format!("invalid capture: {} problems", err.problems.len())),
        "{text}"
    );
}

#[test]
fn header_check_skips_decoding_but_still_checks_sizes() {
    use comvs_core::scene::ImageCheck;
    let dir = common::copy_capture(&common::sample());
    // A truncated PNG keeps its header: only the full decode notices.
    let f = dir.path().join("images/0008.png");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    assert!(Capture::open_with(dir.path(), ImageCheck::Header).is_ok());
    assert!(Capture::open(dir.path()).is_err());
    let g = dir.path().join("images/0012.png");
    image::open(&g)
        .unwrap()
        .resize_exact(100, 80, image::imageops::FilterType::Nearest)
        .save(&g)
        .unwrap();
    let p = Capture::open_with(dir.path(), ImageCheck::Header)
        .unwrap_err()
        .problems;
    assert!(
        p.iter()
            .any(|p| matches!(p, CaptureProblem::ImageSizeMismatch { .. })),
        "{p:?}"
    );
}

/// Regression (hardening issue, found 1): a NAME that is absolute or climbs out with `..` was
/// opened as it stood, so a capture could make the server decode, and the worker overwrite,
/// any file on the host. Such names are now refused before any file is touched.
#[test]
fn image_names_that_escape_the_capture_are_refused() {
    let outside = tempfile::tempdir().unwrap();
    let victim = outside.path().join("victim.png");
    std::fs::copy(common::sample().join("images/0004.png"), &victim).unwrap();
    let climbing = format!("{}{}", "../".repeat(8), victim.display());
    for name in [victim.display().to_string(), climbing, "a/./b.png".into()] {
        let dir = common::copy_capture(&common::sample());
        let line = set_field(&images_txt(dir.path()), "5", 9, &name);
        let p = problems(dir.path());
        let unsafe_names: Vec<_> = p
            .iter()
            .filter_map(|q| match q {
                CaptureProblem::UnsafeImageName {
                    at, image_id, name, ..
                } => Some((at.clone(), *image_id, name.clone())),
                _ => None,
            })
            .collect();
        assert_eq!(unsafe_names.len(), 1, "{name}: {p:?}");
        let (at, id, got) = &unsafe_names[0];
        assert_eq!((at.position.clone(), *id), (Position::Line(line), 5));
        assert_eq!(got, &name);
        // Nothing was opened through the name: no "does not exist"/"unreadable" probe of it.
        for q in &p {
            assert!(!q.file().starts_with(outside.path()), "{q}");
            assert!(
                !matches!(
                    q,
                    CaptureProblem::MissingImageFile { .. }
                        | CaptureProblem::UnreadableImage { .. }
                ),
                "{q}"
            );
        }
        let report = p.iter().find(|q| q.code() == "unsafe_image_name").unwrap();
        assert!(report.to_string().contains("field NAME"), "{report}");
    }
    assert_eq!(
        std::fs::read(&victim).unwrap(),
        std::fs::read(common::sample().join("images/0004.png")).unwrap()
    );
}

/// A small file declaring a 20000×20000 image is refused from its header, before any pixel
/// is decoded (hardening issue, found 6: validation used to decode it, 433 MB peak).
#[test]
fn a_huge_declared_image_is_refused_from_its_header() {
    let dir = common::copy_capture(&common::sample());
    std::fs::write(
        dir.path().join("images/0004.png"),
        common::png_header_only(20_000, 20_000),
    )
    .unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(&p[..], [CaptureProblem::ImageTooLarge { path, size: (20_000, 20_000) }] if path.ends_with("0004.png")),
        "{p:?}"
    );
    assert!(p[0].to_string().contains("400 megapixels"), "{}", p[0]);
    // Within the limit but not the camera's size: a size mismatch, still without decoding.
    std::fs::write(
        dir.path().join("images/0004.png"),
        common::png_header_only(9_000, 9_000),
    )
    .unwrap();
    let p = problems(dir.path());
    assert!(
        matches!(
            &p[..],
            [
                CaptureProblem::ImageSizeMismatch {
                    image_size: (9_000, 9_000),
                    ..
                },
                CaptureProblem::MaskSizeMismatch { .. }
            ]
        ),
        "{p:?}"
    );
}
