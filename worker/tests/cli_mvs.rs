//! `comvs mvs` on the bundled sample at a small size: the files users and COLMAP read.

use std::process::Command;

use comvs_core::data::point_cloud::read_visibility;
use comvs_core::formats::pfm::read_pfm;
use comvs_core::scene::colmap_binary;
use comvs_core::testing;

#[test]
fn mvs_writes_depth_maps_points_workspace_and_metrics() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args([
            "mvs",
            testing::sample().to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--preset",
            "fast",
            "--max-size",
            "128",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{}",
        stdout,
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("points fused"), "{stdout}");

    let depth = read_pfm(&dir.join("depth/0004.depth.pfm")).unwrap();
    assert_eq!((depth.width, depth.height, depth.channels), (128, 96, 1));
    assert!(depth.data.iter().any(|&d| d > 0.0));
    assert_eq!(
        read_pfm(&dir.join("depth/0004.normal.pfm"))
            .unwrap()
            .channels,
        3
    );
    let conf = read_pfm(&dir.join("depth/0004.conf.pfm")).unwrap();
    assert!(conf.data.iter().all(|c| (0.0..=1.0).contains(c)));

    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let points = metrics["points_fused"].as_u64().unwrap() as usize;
    assert!(points > 100, "{metrics}");
    for key in [
        "load_s",
        "patchmatch_s",
        "filter_s",
        "fusion_s",
        "write_s",
        "total_s",
        "per_view_s",
    ] {
        assert!(metrics["timings"][key].as_f64().is_some(), "timings.{key}");
    }
    assert!(metrics["pixels_kept"].as_u64().unwrap() > 0);

    for base in [dir.clone(), dir.join("colmap")] {
        let vis = read_visibility(&base.join("fused.ply.vis")).unwrap();
        assert_eq!(vis.len(), points);
        assert!(
            vis.iter()
                .all(|v| v.len() >= 3 && v.iter().all(|&i| i < 13))
        );
    }
    let (model, problems) = colmap_binary::read_model(&dir.join("colmap/sparse"));
    assert!(problems.is_empty(), "{problems:?}");
    assert_eq!(model.images.len(), 13);
    assert_eq!(
        (
            model.cameras[0].camera.width,
            model.cameras[0].camera.height
        ),
        (128, 96)
    );
    let img = image::open(dir.join("colmap/images/0000.png")).unwrap();
    assert_eq!((img.width(), img.height()), (128, 96));
}

#[test]
fn mvs_refuses_an_invalid_capture() {
    let dir = testing::copy_capture(&testing::sample());
    std::fs::remove_file(dir.path().join("images/0004.png")).unwrap();
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args([
            "mvs",
            dir.path().to_str().unwrap(),
            "--out",
            out.path().join("x").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("0004.png does not exist"));
    assert!(
        !out.path().join("x").exists(),
        "nothing is written for an invalid capture"
    );
}
