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
    check_workspace(&dir, points);
}

/// The COLMAP workspace keeps the capture's ids and shared camera, carries the fused points
/// as points3D with consistent 2D observations, and holds the depth maps in COLMAP's format
/// (interop issue, found 5).
fn check_workspace(dir: &std::path::Path, points: usize) {
    let (sample, _) =
        comvs_core::scene::colmap_text::read_model(&testing::sample().join("sparse/0"));
    let (model, _) = colmap_binary::read_model(&dir.join("colmap/sparse"));
    let ids = |m: &comvs_core::scene::SparseModel| {
        m.images
            .iter()
            .map(|i| (i.id, i.name.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(ids(&model), ids(&sample), "IMAGE_IDs, names and order kept");
    assert_eq!(
        model.cameras.len(),
        sample.cameras.len(),
        "one camera shared"
    );
    assert_eq!(model.points.len(), points);
    let mut observations = 0;
    for p in &model.points {
        assert!(p.track.len() >= 3);
        for t in &p.track {
            let im = model.images.iter().find(|i| i.id == t.image_id).unwrap();
            let obs = im.points2d[t.point2d_idx as usize];
            assert_eq!(obs.point3d_id, Some(p.id));
            assert!((0.0..128.0).contains(&obs.xy[0]) && (0.0..96.0).contains(&obs.xy[1]));
            observations += 1;
        }
    }
    let listed: usize = model.images.iter().map(|i| i.points2d.len()).sum();
    assert_eq!(listed, observations);
    let (w, h, c, depth) = comvs_worker::export::colmap_workspace::read_mat(
        &dir.join("colmap/stereo/depth_maps/0004.png.geometric.bin"),
    )
    .unwrap();
    assert_eq!((w, h, c), (128, 96, 1));
    let ours = read_pfm(&dir.join("depth/0004.depth.pfm")).unwrap();
    assert!(depth == ours.data, "same depth values");
    let (_, _, c, _) = comvs_worker::export::colmap_workspace::read_mat(
        &dir.join("colmap/stereo/normal_maps/0004.png.geometric.bin"),
    )
    .unwrap();
    assert_eq!(c, 3);
    let fusion = std::fs::read_to_string(dir.join("colmap/stereo/fusion.cfg")).unwrap();
    assert_eq!(fusion.lines().count(), 13);
    colmap_stereo_fusion(&dir.join("colmap"));
}

/// COLMAP's own `stereo_fusion` runs on the exported workspace and fuses points. CI installs
/// COLMAP (`.ci/run`); elsewhere the check is skipped with a note.
fn colmap_stereo_fusion(ws: &std::path::Path) {
    let out = ws.join("colmap-fused.ply");
    let Some(o) = comvs_core::testing::run_colmap([
        "stereo_fusion".as_ref(),
        "--workspace_path".as_ref(),
        ws.as_os_str(),
        "--output_path".as_ref(),
        out.as_os_str(),
    ]) else {
        return;
    };
    let log = String::from_utf8_lossy(&o.stdout);
    let fused: usize = log
        .lines()
        .find_map(|l| l.strip_prefix("Number of fused points: "))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no point count in COLMAP's log: {log}"));
    assert!(fused > 20, "COLMAP fused {fused} points: {log}");
    assert!(out.is_file() && ws.join("colmap-fused.ply.vis").is_file());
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
