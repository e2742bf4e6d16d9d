//! Photometric mesh refinement on captures with ground truth (refinement issue,
//! deliverable 6): refines a graph-cut mesh (the MVS-only pipeline's output) with
//! `refine::run::refine_files`, scores the mesh before and after with
//! `../shared/eval/evaluate`, and prints time, peak memory and the MVS stage's time from the
//! mesh's `metrics.json` for the ratio.
//!
//! cargo bench -p comvs-worker --bench refine -- --dataset bunny \
//!     --mesh target/bench-reconstruct/bunny/mvs-only/mesh.ply --max-size 256 \
//!     [--option regularity=0.1 …]
//!
//! `--dataset NAME --mesh PATH` may repeat (one mesh per dataset, in order).

mod common;

use std::path::PathBuf;

use comvs_core::options::{RefineOptions, Validate, overrides};
use comvs_core::scene::Capture;

fn main() {
    let mut datasets: Vec<String> = Vec::new();
    let mut meshes: Vec<PathBuf> = Vec::new();
    let mut max_size = None;
    let mut options = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--dataset" => datasets.push(args.next().expect("--dataset NAME")),
            "--mesh" => meshes.push(args.next().expect("--mesh PATH").into()),
            "--max-size" => max_size = Some(args.next().expect("--max-size N").parse().unwrap()),
            "--option" => options.push(args.next().expect("--option KEY=VALUE")),
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    assert_eq!(datasets.len(), meshes.len(), "one --mesh per --dataset");
    let mut opts = RefineOptions::default();
    if let Some(m) = max_size {
        opts.max_size = m;
    }
    let opts = overrides::apply_strings(&opts, &options).expect("--option");
    opts.validate().expect("options");
    let gpu = comvs_worker::refine::run::lookup_gpu(comvs_worker::gpu::Gpu::shared().ok());
    for (name, mesh) in datasets.iter().zip(&meshes) {
        let dataset = comvs_core::testing::bench_dataset(name);
        let mesh = common::repo().join(mesh);
        let capture = Capture::open(&dataset).expect("capture");
        // target/bench-refine/DATASET/VARIANT, VARIANT the mesh's folder (mvs-only, full…).
        let variant = mesh
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "mesh".into());
        let name = dataset.file_name().unwrap().to_string_lossy().into_owned();
        let out = common::repo()
            .join("target/bench-refine")
            .join(&name)
            .join(&variant);
        let (_, m) = comvs_worker::refine::run::refine_files(
            &capture,
            &mesh,
            &out,
            &opts,
            gpu,
            &mut |_, _| {},
        )
        .expect("refine");
        let before = common::evaluate_mesh(&dataset, &mesh);
        let after = common::evaluate_mesh(&dataset, &out.join("mesh.ply"));
        // The MVS stage's time of the pipeline that made the mesh, when its metrics say.
        let mvs_s = std::fs::read_to_string(mesh.with_file_name("metrics.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["stage_seconds"]["mvs"].as_f64());
        println!(
            "refine {name} ({variant}): {} views, {} pairs, {} → {} faces, 1 − ZNCC {:.4} → {:.4}, {:.1} s \
             (load {:.1} s), peak {:.0} MB{}",
            m.views,
            m.pairs,
            m.faces_before,
            m.faces_after,
            m.energy_before,
            m.energy_after,
            m.timings.total_s,
            m.timings.load_s,
            m.timings.peak_memory_bytes as f64 / 1e6,
            mvs_s
                .map(|s| format!(", MVS stage {s:.0} s → {:.2}× of it", m.timings.total_s / s))
                .unwrap_or_default()
        );
        for s in &m.scales {
            println!(
                "  scale {} ({}×{}): {} splits, {} collapses, {} faces, 1 − ZNCC {:.4} → {:.4}, {:.1} s",
                s.scale,
                s.width,
                s.height,
                s.remesh.splits,
                s.remesh.collapses,
                s.faces,
                s.energy.first().copied().unwrap_or(f64::NAN),
                s.energy.last().copied().unwrap_or(f64::NAN),
                s.seconds
            );
        }
        println!("  manifold problems after: {}", m.manifold_problems);
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        println!("  | mesh | accuracy | completeness | Chamfer | F-score | MAE | faces |");
        for (label, e) in [("graph cut", &before), ("refined", &after)] {
            println!(
                "  | {label} | {:.5} | {:.5} | {:.5} | {:.3} | {:.4} | {} |",
                f(e, "accuracy"),
                f(e, "completeness"),
                f(e, "chamfer"),
                f(e, "fscore"),
                f(e, "mae"),
                e["faces"]
            );
        }
        let ratio = |k: &str| 1.0 - f(&after, k) / f(&before, k);
        println!(
            "  accuracy {:+.1} %, Chamfer {:+.1} % better; F-score {:.3} → {:.3}",
            100.0 * ratio("accuracy"),
            100.0 * ratio("chamfer"),
            f(&before, "fscore"),
            f(&after, "fscore")
        );
    }
}
