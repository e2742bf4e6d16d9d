//! `comvs refine-mesh` as users run it (refinement issue): a noisy mesh of a textured plane
//! capture on disk moves onto the plane, the outputs and metrics are written, bad meshes are
//! clear errors; and `comvs reconstruct --option refine=true` runs the `refine` stage.

mod plane_capture;

use std::path::Path;
use std::process::{Command, Output};

use comvs_core::data::Mesh;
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

/// An `n × n` grid over the plane's textured part at z = DEPTH + `bump`.
fn plane_mesh(n: usize, bump: impl Fn(usize, usize) -> f32) -> Mesh {
    let s = 1.2f32;
    let mut m = Mesh::default();
    for j in 0..n {
        for i in 0..n {
            let x = -s + 2.0 * s * i as f32 / (n - 1) as f32;
            let y = -s + 2.0 * s * j as f32 / (n - 1) as f32;
            m.positions
                .push([x, y, plane_capture::DEPTH as f32 + bump(i, j)]);
            m.colors.push([128, 128, 128]);
        }
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = (j * n + i) as u32;
            let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
            // Counter-clockwise seen from the cameras (at z = 0, looking along +z).
            m.triangles.push([a, b, c]);
            m.triangles.push([b, d, c]);
        }
    }
    m.compute_normals();
    m
}

fn mean_offset(m: &Mesh) -> f64 {
    m.positions
        .iter()
        .map(|p| (p[2] as f64 - plane_capture::DEPTH).abs())
        .sum::<f64>()
        / m.positions.len() as f64
}

#[test]
fn refine_mesh_moves_a_noisy_mesh_onto_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture");
    plane_capture::write_capture(&capture, 8, 128, 96);
    let mut rng = testing::Rng::new(3);
    let noise: Vec<f32> = (0..17 * 17)
        .map(|_| (rng.f64() as f32 - 0.5) * 0.3)
        .collect();
    let noisy = plane_mesh(17, |i, j| noise[j * 17 + i]);
    let input = dir.path().join("noisy.ply");
    noisy.write_ply(&input).unwrap();
    let out = dir.path().join("refined");
    let o = comvs(&[
        "refine-mesh",
        capture.to_str().unwrap(),
        "--mesh",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--max-size",
        "128",
        "--option",
        "refine.iterations=25",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("wrote"), "{}", text(&o));
    for f in ["mesh.glb", "mesh.ply", "metrics.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let refined = Mesh::read_ply(&out.join("mesh.ply")).unwrap();
    let (before, after) = (mean_offset(&noisy), mean_offset(&refined));
    eprintln!("mean |z − depth| {before:.4} → {after:.4}");
    assert!(after * 2.0 < before, "{before} → {after}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["faces_before"], noisy.triangles.len());
    assert_eq!(m["faces_after"], refined.triangles.len());
    assert_eq!(m["manifold_problems"], 0);
    assert_eq!(m["views"], 8);
    assert!(m["energy_after"].as_f64().unwrap() < m["energy_before"].as_f64().unwrap());
    let scales = m["scales"].as_array().unwrap();
    assert_eq!(scales.len(), 2);
    assert_eq!(scales[0]["energy"].as_array().unwrap().len(), 25);
    assert!(scales[1]["seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(m["options"]["iterations"], 25);
    // The vertices take the images' colours (the input mesh was uniform grey).
    let coloured = refined
        .colors
        .iter()
        .filter(|c| **c != [128, 128, 128])
        .count();
    assert!(
        coloured * 10 > refined.colors.len() * 9,
        "{coloured} of {}",
        refined.colors.len()
    );
    let err: f64 = refined
        .positions
        .iter()
        .zip(&refined.colors)
        .filter(|(_, c)| **c != [128, 128, 128])
        .map(|(p, c)| {
            let truth = plane_capture::colour(p[0] as f64, p[1] as f64);
            (0..3)
                .map(|k| (c[k] as f64 / 255.0 - truth[k]).abs())
                .sum::<f64>()
                / 3.0
        })
        .sum::<f64>()
        / coloured as f64;
    assert!(err < 0.08, "mean colour error {err}");
    // The glb carries the refined mesh (read back with the gltf crate).
    let glb = comvs_worker::export::gltf::read_glb(&out.join("mesh.glb")).unwrap();
    assert_eq!(glb.triangles.len(), refined.triangles.len());

    // A face budget (the glb as input: back in the capture's frame) simplifies the result.
    let budget = dir.path().join("budget");
    let o = comvs(&[
        "refine-mesh",
        capture.to_str().unwrap(),
        "--mesh",
        out.join("mesh.glb").to_str().unwrap(),
        "--out",
        budget.to_str().unwrap(),
        "--max-size",
        "128",
        "--scales",
        "1",
        "--option",
        "iterations=2",
        "--option",
        "max_faces=200",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let small = Mesh::read_ply(&budget.join("mesh.ply")).unwrap();
    assert!(small.triangles.len() <= 200, "{}", small.triangles.len());
}

#[test]
fn bad_meshes_and_options_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture");
    plane_capture::write_capture(&capture, 3, 32, 24);
    let run = |mesh: &Path, extra: &[&str]| {
        let mut args = vec![
            "refine-mesh",
            capture.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
            "--out",
        ];
        let out = dir.path().join("out");
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        comvs(&args)
    };
    let check = |o: Output, says: &str| {
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(says), "expected {says:?} in {}", text(&o));
    };
    check(
        run(&dir.path().join("none.ply"), &[]),
        "none.ply: no such file",
    );
    let empty = dir.path().join("empty.ply");
    Mesh::default().write_ply(&empty).unwrap();
    check(run(&empty, &[]), "the mesh has no faces");
    let away = dir.path().join("away.ply");
    let mut m = plane_mesh(3, |_, _| 0.0);
    m.positions.iter_mut().for_each(|p| p[2] = -50.0);
    m.write_ply(&away).unwrap();
    check(run(&away, &[]), "outside every view");
    let txt = dir.path().join("mesh.obj");
    std::fs::write(&txt, "v 0 0 0\n").unwrap();
    check(run(&txt, &[]), "expected a .ply or .glb mesh");
    let good = dir.path().join("good.ply");
    plane_mesh(3, |_, _| 0.0).write_ply(&good).unwrap();
    check(
        run(&good, &["--option", "regularity=2"]),
        "refine.regularity",
    );
    check(run(&good, &["--option", "nope=1"]), "refine.nope");
}

/// The `refine` stage (on by default; `refine=true` here to say so): the graph-cut mesh in WORK/mesh/, the refined one
/// in WORK, its metrics under `refine` in the run's metrics.json.
#[test]
fn reconstruct_with_refine_runs_the_refine_stage() {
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
        "--option",
        "refine=true",
        "--option",
        "refine.iterations=3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    for f in [
        "mesh/mesh.ply",
        "mesh/mesh.glb",
        "mesh/metrics.json",
        "refine/metrics.json",
        "mesh.glb",
        "mesh.ply",
        "metrics.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let refined = Mesh::read_ply(&out.join("mesh.ply")).unwrap();
    assert_eq!(m["refine"]["faces_after"], refined.triangles.len(), "{m}");
    // The top level counts the published (refined) mesh.
    assert_eq!(m["faces"], refined.triangles.len(), "{m}");
    assert_eq!(m["refine"]["options"]["max_size"], 256);
    assert!(m["stage_seconds"]["refine"].as_f64().is_some(), "{m}");
    let glb = comvs_worker::export::gltf::read_glb(&out.join("mesh.glb")).unwrap();
    assert_eq!(glb.triangles.len(), refined.triangles.len());
}
