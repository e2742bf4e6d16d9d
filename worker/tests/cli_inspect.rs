//! `comvs inspect` as a user runs it: the real binary on the bundled sample (text and binary
//! models) and corrupted copies.

use std::path::Path;
use std::process::{Command, Output};

use comvs_core::testing;

fn comvs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args(args)
        .output()
        .expect("run comvs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn inspect_prints_a_summary_of_the_sample() {
    let sample = testing::sample();
    let out = comvs(&["inspect", sample.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    for needle in [
        "cameras     1",
        "images      13",
        "points3D    5387",
        "source views by covisibility",
        "0000.png  256x192  -> ",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

#[test]
fn inspect_json_has_the_documented_fields() {
    // The sample as shipped (COLMAP text) and rewritten as a binary model.
    let binary = testing::copy_capture(&testing::sample());
    let sparse = binary.path().join("sparse/0");
    let (model, _) = comvs_core::scene::colmap_text::read_model(&sparse);
    for f in ["cameras.txt", "images.txt", "points3D.txt"] {
        std::fs::remove_file(sparse.join(f)).unwrap();
    }
    comvs_core::scene::colmap_binary::write_model(&sparse, &model).unwrap();
    // An image COLMAP did not register: skipped and listed.
    std::fs::copy(
        binary.path().join("images/0000.png"),
        binary.path().join("images/unregistered.png"),
    )
    .unwrap();
    for (capture, format) in [
        (testing::sample(), "colmap_text"),
        (binary.path().to_path_buf(), "colmap_binary"),
    ] {
        let (images, size) = (13, [256, 192]);
        let out = comvs(&["inspect", "--json", capture.to_str().unwrap()]);
        assert!(out.status.success(), "{}", stderr(&out));
        let v: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("one JSON object");
        assert_eq!(v["cameras"], 1);
        assert_eq!(v["format"], format);
        assert_eq!(v["images"], images);
        assert!(v["points3d"].as_u64().unwrap() > 1000);
        let unused = if format == "colmap_binary" {
            serde_json::json!(["images/unregistered.png"])
        } else {
            serde_json::json!([])
        };
        assert_eq!(v["unused_images"], unused);
        let views = v["views"].as_array().unwrap();
        assert_eq!(views.len(), images);
        for view in views {
            assert!(view["name"].as_str().unwrap().ends_with(".png"));
            assert_eq!(view["size"], serde_json::json!(size));
            let src = view["source_views"].as_array().unwrap();
            assert!(!src.is_empty() && src.len() <= 8, "{view}");
            assert_eq!(src.len(), view["source_scores"].as_array().unwrap().len());
        }
    }
}

#[test]
fn inspect_max_size_scales_views() {
    let out = comvs(&[
        "inspect",
        "--json",
        "--max-size",
        "128",
        testing::sample().to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(v["views"][0]["size"], serde_json::json!([128, 96]));
    assert_eq!(v["max_size"], 128);
}

fn corrupt(dir: &Path) {
    std::fs::remove_file(dir.join("images/0004.png")).unwrap();
    let png = dir.join("images/0008.png");
    let bytes = std::fs::read(&png).unwrap();
    std::fs::write(&png, &bytes[..bytes.len() / 2]).unwrap();
    let images = dir.join("sparse/0/images.txt");
    let line = testing::line_of_id(&images, "17");
    testing::edit_line(&images, line, |l| {
        let mut f: Vec<String> = l.split_whitespace().map(str::to_owned).collect();
        f[1] = "nan".into();
        f.join(" ")
    });
}

#[test]
fn inspect_lists_every_problem_of_a_corrupted_capture() {
    let dir = testing::copy_capture(&testing::sample());
    corrupt(dir.path());
    let out = comvs(&["inspect", dir.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("invalid capture: 3 problems"), "{err}");
    assert!(err.contains("images/0004.png does not exist"), "{err}");
    assert!(err.contains("0008.png: unreadable image"), "{err}");
    assert!(
        err.contains("images.txt:") && err.contains("image 17 field QW, QX, QY, QZ"),
        "{err}"
    );

    let out = comvs(&["inspect", "--json", dir.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let codes: Vec<&str> = v["problems"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["code"].as_str().unwrap())
        .collect();
    assert_eq!(
        codes,
        ["bad_pose", "missing_image_file", "unreadable_image"]
    );
}

#[test]
fn inspect_of_a_missing_directory_fails_cleanly() {
    let out = comvs(&["inspect", "/nonexistent/capture"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("not a directory"));
}

#[test]
fn help_describes_the_commands() {
    let out = comvs(&["--help"]);
    assert!(out.status.success());
    let text = stdout(&out);
    assert!(text.contains("inspect") && text.contains("gpu"));
    let out = comvs(&["inspect", "--help"]);
    assert!(stdout(&out).contains("--max-size"));
}

#[test]
fn gpu_reports_an_adapter() {
    let out = comvs(&["gpu"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("adapter"));
}

/// On a headless machine without XDG_RUNTIME_DIR the Vulkan loader's device-select layer
/// printed "error: XDG_RUNTIME_DIR is invalid or not set" on every GPU run (interop issue,
/// found 7); the binaries turn that layer off there.
#[test]
fn gpu_runs_without_a_runtime_dir_print_no_stray_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .arg("gpu")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        !stderr(&out).contains("XDG_RUNTIME_DIR"),
        "{}",
        stderr(&out)
    );
}
