//! Meshing benchmark (not a timed test):
//!
//! ```text
//! cargo bench -p comvs-worker --bench mesh -- [--delaunay N] [--dataset NAME|PATH --mvs DIR]...
//! ```
//!
//! - Delaunay throughput, single-threaded, on N uniform random points and N points near a
//!   surface (a noisy torus), with the memory the triangulation holds.
//! - For each `--dataset NAME --mvs DIR` pair (DIR from `comvs mvs` or the MVS bench): graph cut
//!   and TSDF meshing of the same MVS output, face counts, timings, peak memory, and the
//!   evaluator's scores for both.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::options::{MeshMethod, MeshOptions};
use comvs_core::scene::Capture;
use comvs_core::testing::Rng;
use comvs_worker::mesh::delaunay::Delaunay;
use comvs_worker::mesh::run::{peak_memory_bytes, run};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn rss() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |p| p * 4096)
}

/// CPU seconds (user + system) of this process so far: on a shared machine the wall time of a
/// single-threaded run includes the time it waited for a core; this does not.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which may hold spaces) in parentheses; utime and stime
    // are the 12th and 13th of them, in clock ticks (100 per second on Linux).
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map_or("", |(_, rest)| rest)
        .split_whitespace()
        .collect();
    let tick = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (tick(11) + tick(12)) / 100.0
}

fn delaunay_bench(n: usize) {
    let mut rng = Rng::new(1);
    let uniform: Vec<[f64; 3]> = (0..n).map(|_| [rng.f64(), rng.f64(), rng.f64()]).collect();
    let torus: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            let (u, v) = (
                rng.f64() * std::f64::consts::TAU,
                rng.f64() * std::f64::consts::TAU,
            );
            let r = 0.3 + 0.002 * (rng.f64() - 0.5);
            [
                (1.0 + r * v.cos()) * u.cos(),
                (1.0 + r * v.cos()) * u.sin(),
                r * v.sin(),
            ]
        })
        .collect();
    for (name, pts) in [("uniform", &uniform), ("surface (torus)", &torus)] {
        let before = rss();
        let (t, c) = (Instant::now(), cpu_seconds());
        let dt = Delaunay::build(pts).expect("delaunay");
        let (s, c) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
        let after = rss();
        println!(
            "delaunay {name:16} {n} points: {:.2} s wall, {:.2} s CPU, {:.0} k points/s (wall), {} tetrahedra, {:.0} MB held ({:.0} MB per million points)",
            s,
            c,
            n as f64 / s / 1e3,
            dt.finite_count(),
            (after.saturating_sub(before)) as f64 / 1e6,
            (after.saturating_sub(before)) as f64 / 1e6 / (n as f64 / 1e6)
        );
    }
}

fn evaluate(dataset: &Path, mesh: &Path) -> String {
    let evaluate = repo().join("../shared/eval/evaluate");
    let json = mesh.with_extension("eval.json");
    let ok = std::process::Command::new(&evaluate)
        .args([
            "--dataset",
            dataset.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        return "evaluator unavailable".into();
    }
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let f = |k: &str| e[k].as_f64().unwrap_or(f64::NAN);
    format!(
        "accuracy {:.5} completeness {:.5} chamfer {:.5} F {:.3} MAE {:.4}",
        f("accuracy"),
        f("completeness"),
        f("chamfer"),
        f("fscore"),
        f("mae")
    )
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut n = 1_000_000usize;
    let mut pairs: Vec<(String, PathBuf)> = Vec::new();
    let mut pending: Option<String> = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--delaunay" => n = args.next().expect("N").parse().expect("number"),
            "--dataset" => pending = Some(args.next().expect("NAME")),
            "--mvs" => {
                // Relative to the repository root (cargo runs benches from the crate folder).
                let dir = PathBuf::from(args.next().expect("DIR"));
                let dir = if dir.is_absolute() {
                    dir
                } else {
                    repo().join(dir)
                };
                pairs.push((pending.take().expect("--dataset before --mvs"), dir));
            }
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    if n > 0 {
        delaunay_bench(n);
    }
    for (name, mvs) in pairs {
        let dataset = comvs_core::testing::bench_dataset(&name);
        let capture = Capture::open(&dataset).expect("capture");
        let mvs_metrics: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(mvs.join("metrics.json")).expect("mvs metrics"),
        )
        .unwrap();
        let max_size = mvs_metrics["options"]["max_size"].as_u64().unwrap() as u32;
        for method in [MeshMethod::Graphcut, MeshMethod::Tsdf] {
            let out = repo()
                .join("target/bench-mesh")
                .join(&name)
                .join(format!("{method:?}").to_lowercase());
            let opts = MeshOptions {
                method,
                max_size,
                ..Default::default()
            };
            let before = peak_memory_bytes();
            let (_, m) = run(&capture, &mvs.join("fused.ply"), None, &opts, &out).expect("mesh");
            println!(
                "{name} {method:?}: {} points -> {} merged, {} tetrahedra, {} faces, {:.2} s (delaunay {:.2}, rays {:.2}, maxflow {:.2}, tsdf {:.2}, clean {:.2}), peak memory {} MB (was {} MB)",
                m.points_in,
                m.vertices_after_merge,
                m.tetrahedra,
                m.faces,
                m.timings.total_s,
                m.timings.delaunay_s,
                m.timings.rays_s,
                m.timings.maxflow_s,
                m.timings.tsdf_s,
                m.timings.clean_s,
                m.peak_memory_bytes / (1 << 20),
                before / (1 << 20)
            );
            println!("  {}", evaluate(&dataset, &out.join("mesh.ply")));
        }
    }
}
