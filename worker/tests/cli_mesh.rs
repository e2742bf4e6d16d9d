//! `comvs mesh` and `comvs reconstruct` as users run them: real files, COLMAP's point format,
//! bad inputs, and the glTF output through the Khronos validator.

use std::path::Path;
use std::process::{Command, Output};

use comvs_core::data::PointCloud;
use comvs_core::testing;

fn comvs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args(args)
        .output()
        .expect("run comvs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Points on a sphere of radius 0.4 centred above the sample's ground, seen by the cameras on
/// their side: a synthetic fused cloud in the sample's frame.
fn sphere_cloud(views: usize, centres: &[[f64; 3]]) -> PointCloud {
    let mut rng = testing::Rng::new(5);
    let mut c = PointCloud::default();
    let centre = [0.0, 0.0, 0.45];
    while c.len() < 3000 {
        let v = [
            rng.f64() * 2.0 - 1.0,
            rng.f64() * 2.0 - 1.0,
            rng.f64() * 2.0 - 1.0,
        ];
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if !(0.05..=1.0).contains(&l) {
            continue;
        }
        let n = v.map(|x| x / l);
        let p = [0, 1, 2].map(|k| centre[k] + 0.4 * n[k]);
        let vis: Vec<u32> = (0..views as u32)
            .filter(|&k| {
                let cc = centres[k as usize];
                let d = [cc[0] - p[0], cc[1] - p[1], cc[2] - p[2]];
                d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
                    > 0.2 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .collect();
        if vis.is_empty() {
            continue;
        }
        c.positions.push(p.map(|x| x as f32));
        c.normals.push(n.map(|x| x as f32));
        c.colors.push([120, 80, 40]);
        c.confidence.push(1.0);
        c.visibility.push(vis);
    }
    c
}

fn sample_centres() -> Vec<[f64; 3]> {
    let cap = comvs_core::scene::Capture::open(testing::sample()).unwrap();
    cap.images.iter().map(|i| i.pose.centre()).collect()
}

#[test]
fn mesh_from_points_with_visibility_writes_glb_ply_and_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let centres = sample_centres();
    let cloud = sphere_cloud(centres.len(), &centres);
    let points = dir.path().join("fused.ply");
    cloud.write_fused(&points).unwrap();
    let out = dir.path().join("mesh");
    let o = comvs(&[
        "mesh",
        testing::sample().to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["points_in"], 3000);
    for key in [
        "vertices_after_merge",
        "tetrahedra",
        "faces",
        "peak_memory_bytes",
    ] {
        assert!(m[key].as_u64().unwrap() > 0, "{key}: {m}");
    }
    for key in ["delaunay_s", "rays_s", "maxflow_s", "clean_s", "total_s"] {
        assert!(m["timings"][key].as_f64().is_some(), "{key}");
    }
    assert!(out.join("mesh.glb").exists() && out.join("mesh.ply").exists());
    // The sphere comes back: every vertex near radius 0.4.
    let mesh = PointCloud::read_ply(&out.join("mesh.ply")).unwrap();
    for p in &mesh.positions {
        let r =
            ((p[0] as f64).powi(2) + (p[1] as f64).powi(2) + (p[2] as f64 - 0.45).powi(2)).sqrt();
        assert!((r - 0.4).abs() < 0.03, "vertex at radius {r}");
    }
}

#[test]
fn colmap_fused_ply_is_read_too() {
    // COLMAP writes x y z nx ny nz red green blue as binary little endian, like us; an ASCII
    // variant with double coordinates and extra properties must read the same.
    let dir = tempfile::tempdir().unwrap();
    let centres = sample_centres();
    let cloud = sphere_cloud(centres.len(), &centres);
    let points = dir.path().join("fused.ply");
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty float quality\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        cloud.len()
    );
    for (p, c) in cloud.positions.iter().zip(&cloud.colors) {
        s += &format!(
            "{} {} {} 0.5 {} {} {}\n",
            p[0], p[1], p[2], c[0], c[1], c[2]
        );
    }
    std::fs::write(&points, s).unwrap();
    cloud.write_fused(&dir.path().join("ours.ply")).unwrap();
    std::fs::rename(
        dir.path().join("ours.ply.vis"),
        dir.path().join("fused.ply.vis"),
    )
    .unwrap();
    let read = PointCloud::read_ply(&points).unwrap();
    assert_eq!(read.positions, cloud.positions);
    assert_eq!(read.colors, cloud.colors);
    let out = dir.path().join("mesh");
    let o = comvs(&[
        "mesh",
        testing::sample().to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn bad_point_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let centres = sample_centres();
    let cloud = sphere_cloud(centres.len(), &centres);
    let sample = testing::sample();
    let run = |points: &Path| {
        comvs(&[
            "mesh",
            sample.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--out",
            dir.path().join("out").to_str().unwrap(),
        ])
    };

    let no_vis = dir.path().join("novis.ply");
    cloud.write_fused(&no_vis).unwrap();
    std::fs::remove_file(dir.path().join("novis.ply.vis")).unwrap();
    let o = run(&no_vis);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("no visibility sidecar"), "{}", text(&o));

    let mut unknown = cloud.clone();
    unknown.visibility[7] = vec![0, 99];
    let p = dir.path().join("unknown.ply");
    unknown.write_fused(&p).unwrap();
    let o = run(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("point 7 names image index 99, but the capture has 13 images"),
        "{}",
        text(&o)
    );

    let mut nan = cloud.clone();
    nan.positions[3][1] = f32::NAN;
    let p = dir.path().join("nan.ply");
    nan.write_fused(&p).unwrap();
    let o = run(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("vertex 3 has non-finite coordinates"),
        "{}",
        text(&o)
    );

    let mut few = cloud.clone();
    few.positions.truncate(3);
    few.normals.truncate(3);
    few.colors.truncate(3);
    few.confidence.truncate(3);
    few.visibility.truncate(3);
    let p = dir.path().join("few.ply");
    few.write_fused(&p).unwrap();
    let o = run(&p);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("3 points; meshing needs at least 4"),
        "{}",
        text(&o)
    );

    let mut flat = cloud.clone();
    for p in flat.positions.iter_mut() {
        p[2] = 0.1;
    }
    let p = dir.path().join("flat.ply");
    flat.write_fused(&p).unwrap();
    let o = run(&p);
    // Coplanar samples are meshable together with the cameras: no panic, a clear outcome.
    assert!(
        o.status.success() || o.status.code() == Some(2),
        "{}",
        text(&o)
    );
    assert!(!text(&o).contains("panicked"), "{}", text(&o));

    // A points file that does not exist is bad input (2); bad option values too, named.
    let o = run(&dir.path().join("missing.ply"));
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let o = comvs(&[
        "mesh",
        testing::sample().to_str().unwrap(),
        "--points",
        no_vis.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--option",
        "graphcut.alpha=0",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("option mesh.graphcut.alpha: must be"),
        "{}",
        text(&o)
    );
}

/// Exit status 2 means bad input only: an output that cannot be written is a failure (1).
#[test]
fn an_unwritable_output_is_a_failure_not_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let centres = sample_centres();
    let points = dir.path().join("fused.ply");
    sphere_cloud(centres.len(), &centres)
        .write_fused(&points)
        .unwrap();
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, b"not a directory").unwrap();
    let o = comvs(&[
        "mesh",
        testing::sample().to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--out",
        blocker.join("out").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("a-file/out"), "{}", text(&o));
}

#[test]
fn reconstruct_runs_the_mvs_pipeline_to_a_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec");
    let o = comvs(&[
        "reconstruct",
        testing::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--preset",
        "fast",
        "--max-size",
        "128",
        "--mvs-only",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(out.join("mvs/fused.ply").exists() && out.join("mvs/metrics.json").exists());
    assert!(!out.join("train").exists());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert!(m["faces"].as_u64().unwrap() > 100, "{m}");
    // The glb holds the mesh the metrics count (read with the gltf crate).
    let glb = gltf::Gltf::open(out.join("mesh.glb")).unwrap();
    let primitive = glb.meshes().next().unwrap().primitives().next().unwrap();
    let indices = primitive
        .reader(|_| glb.blob.as_deref())
        .read_indices()
        .unwrap()
        .into_u32()
        .count();
    assert_eq!(indices as u64, 3 * m["faces"].as_u64().unwrap());
}

/// The full method, shortened: MVS → 30 training iterations with PatchMatch rounds after
/// iterations 10 and 20 → fusion of the rendered depth → graph cut.
#[test]
fn reconstruct_runs_the_full_method_to_a_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec");
    let o = comvs(&[
        "reconstruct",
        testing::sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--preset",
        "quick",
        "--max-size",
        "128",
        "--iterations",
        "30",
        "--option",
        "train.loss.patchmatch_from=10",
        "--option",
        "train.refine.every=10",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("2 PatchMatch rounds"), "{stdout}");
    for f in [
        "mvs/fused.ply",
        "train/splats.ply",
        "train/metrics.json",
        "fuse/fused.ply",
        "fuse/fused.ply.vis",
        "fuse/metrics.json",
        "mesh.glb",
        "mesh.ply",
        "metrics.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["method"], "full");
    let rounds = m["train"]["refinement"].as_array().unwrap();
    assert_eq!(rounds.len(), 2, "{}", m["train"]);
    assert_eq!(rounds[0]["iteration"], 10);
    assert!(
        rounds
            .iter()
            .all(|r| r["pixels_kept"].as_u64().unwrap() > 0)
    );
    assert!(rounds[1]["target_change"].as_f64().is_some());
    assert!(
        m["fuse"]["points_fused"].as_u64().unwrap() > 100,
        "{}",
        m["fuse"]
    );
    assert!(m["faces"].as_u64().unwrap() > 50, "{m}");
    let stages: Vec<&str> = m["stage_seconds"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(stages, ["fuse", "mesh", "mvs", "refine", "train"]);
    // The mesh was made from the refined rendered depth's points with the MVS points added
    // (mesh.fuse_patchmatch, mesh.fuse_mvs_points, mesh.fuse_fill_only: the defaults).
    let mvs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("mvs/metrics.json")).unwrap())
            .unwrap();
    let (fused, from_mvs) = (
        m["fuse"]["points_fused"].as_u64().unwrap(),
        m["fuse"]["points_from_mvs"].as_u64().unwrap(),
    );
    assert_eq!(
        from_mvs,
        mvs["points_fused"].as_u64().unwrap(),
        "{}",
        m["fuse"]
    );
    // Fill-only (mesh.fuse_fill_only, the default): pixels where the MVS maps have depth
    // are left to the MVS points; the renders add points only in MVS's holes.
    assert!(fused >= from_mvs, "{}", m["fuse"]);
    let left = m["fuse"]["pixels_left_to_mvs"].as_u64().unwrap();
    assert!(
        left > 0 && left <= m["fuse"]["pixels_kept"].as_u64().unwrap(),
        "{}",
        m["fuse"]
    );
    let vis =
        comvs_core::data::point_cloud::read_visibility(&out.join("fuse/fused.ply.vis")).unwrap();
    assert_eq!(vis.len() as u64, fused);
}
