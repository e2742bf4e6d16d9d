//! The ablation table of the whole method (not a timed test): `comvs reconstruct` variants
//! side by side on captures with ground truth, each mesh scored by `../shared/eval/evaluate`
//! and each trained model's held-out renders by `../shared/eval/score-renders`.
//!
//! ```text
//! cargo bench -p comvs-worker --bench reconstruct -- [--dataset NAME|PATH]...
//!     [--preset quick|fast|paper] [--max-size N] [--iterations N]
//!     [--variants full,no-patchmatch,sfm,tsdf,mvs-only] [--option KEY=VALUE]...
//!     [--mvs-from DIR] [--train-from [VARIANT=]DIR]... [--work DIR]
//! ```
//!
//! `--mvs-from DIR` takes an MVS stage's folder (with `fused.ply`) as the shared MVS stage and
//! `--train-from DIR` a training folder (`splats.ply`, e.g. the training bench's MVS variant,
//! made with the same preset) as the full variant's training, which then resumes after it:
//! hours of CPU training measured once serve both benches. `--train-from VARIANT=DIR` does
//! the same for another trained variant (`no-patchmatch=DIR`, `sfm=DIR`); a bare DIR is the
//! full variant's.
//!
//! - `full`: MVS → Gaussians with mutual supervision → fused rendered depth → graph cut;
//! - `no-patchmatch`: the same without PatchMatch rounds and L_pm;
//! - `sfm`: SfM initialisation (no MVS stage);
//! - `tsdf`: the full method's trained model, TSDF over its filtered rendered depth;
//! - `mvs-only`: MVS → graph cut of the fused MVS points.
//!
//! Work goes to `target/bench-reconstruct/NAME/VARIANT/` (or `DIR/VARIANT/` with `--work DIR`,
//! so a run with other options does not wipe an earlier one's folder). Stages that two variants share are
//! computed once: the MVS stage (copied into the variants that need it, which resume after
//! it) and, for `tsdf`, the full variant's training; a later run with the same options
//! reuses them (so `--variants tsdf` alone runs only that variant's fusion and mesh). Printed per variant: accuracy,
//! completeness, Chamfer, F-score, MAE/RMSE (for aerial captures), faces, held-out PSNR/SSIM,
//! seconds per stage; then one Markdown table.

mod common;

use std::path::Path;

use comvs_core::options::PipelineOptions;
use comvs_core::scene::Capture;
use comvs_worker::pipeline::{Pipeline, RunMetrics, StageId};

struct Args {
    datasets: Vec<String>,
    preset: String,
    max_size: Option<u32>,
    iterations: Option<u32>,
    variants: Vec<String>,
    options: Vec<String>,
    mvs_from: Option<std::path::PathBuf>,
    /// Trained folders to reuse, by variant (`full`, `no-patchmatch`, `sfm`).
    train_from: Vec<(String, std::path::PathBuf)>,
    work: Option<std::path::PathBuf>,
}

const VARIANTS: [&str; 5] = ["full", "no-patchmatch", "sfm", "tsdf", "mvs-only"];
/// The variants that train a model of their own (`tsdf` meshes full's).
const TRAINED: [&str; 3] = ["full", "no-patchmatch", "sfm"];

fn args() -> Args {
    let mut a = Args {
        datasets: Vec::new(),
        preset: "quick".into(),
        max_size: None,
        iterations: None,
        variants: VARIANTS.map(String::from).into(),
        options: Vec::new(),
        mvs_from: None,
        train_from: Vec::new(),
        work: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--dataset" => a.datasets.push(it.next().expect("--dataset NAME")),
            "--preset" => a.preset = it.next().expect("--preset NAME"),
            "--max-size" => a.max_size = Some(it.next().unwrap().parse().unwrap()),
            "--iterations" => a.iterations = Some(it.next().unwrap().parse().unwrap()),
            "--variants" => a.variants = it.next().unwrap().split(',').map(str::to_owned).collect(),
            "--option" => a.options.push(it.next().expect("--option KEY=VALUE")),
            "--mvs-from" => a.mvs_from = Some(it.next().expect("--mvs-from DIR").into()),
            "--train-from" => {
                let x = it.next().expect("--train-from [VARIANT=]DIR");
                // A prefix that names no variant is part of the path.
                a.train_from.push(match x.split_once('=') {
                    Some((v, dir)) if VARIANTS.contains(&v) => (v.to_owned(), dir.into()),
                    _ => ("full".to_owned(), x.into()),
                });
            }
            "--work" => a.work = Some(it.next().expect("--work DIR").into()),
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    for v in &a.variants {
        assert!(VARIANTS.contains(&v.as_str()), "unknown variant {v}");
    }
    for (v, dir) in &a.train_from {
        assert!(
            TRAINED.contains(&v.as_str()),
            "--train-from {v}=DIR: only full, no-patchmatch and sfm train"
        );
        assert!(
            dir.join("splats.ply").is_file(),
            "--train-from {}: no splats.ply",
            dir.display()
        );
    }
    if a.datasets.is_empty() {
        a.datasets = vec!["bunny".into()];
    }
    assert!(
        a.work.is_none() || a.datasets.len() == 1,
        "--work DIR takes one --dataset"
    );
    a
}

fn options(a: &Args, variant: &str) -> PipelineOptions {
    let mut pairs = vec![(
        "preset".to_owned(),
        serde_json::Value::from(a.preset.clone()),
    )];
    if let Some(m) = a.max_size {
        pairs.push(("max_size".into(), m.into()));
    }
    if let Some(n) = a.iterations {
        pairs.push(("train.iterations".into(), n.into()));
    }
    pairs.extend(comvs_core::options::overrides::parse_all(&a.options).expect("--option"));
    match variant {
        "no-patchmatch" => pairs.push(("patchmatch".into(), false.into())),
        "sfm" => pairs.push(("init".into(), "sfm".into())),
        "tsdf" => pairs.push(("mesh.method".into(), "tsdf".into())),
        "mvs-only" => pairs.push(("method".into(), "mvs-only".into())),
        _ => {}
    }
    PipelineOptions::from_pairs(&pairs).expect("bench options")
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

struct Row {
    variant: String,
    eval: serde_json::Value,
    renders: serde_json::Value,
    metrics: RunMetrics,
    seconds: f64,
}

fn main() {
    let a = args();
    let base = common::repo().join("target/bench-reconstruct");
    for name in &a.datasets {
        let dataset = comvs_core::testing::bench_dataset(name);
        let label = dataset.file_name().unwrap().to_string_lossy().into_owned();
        let capture = Capture::open(&dataset).expect("capture");
        let work = a.work.clone().unwrap_or_else(|| base.join(&label));
        // Shared stages from an earlier run with the same options are reused (so one variant
        // can be run again alone); other options start over.
        let stamp = work.join("options.json");
        let key = serde_json::to_string(&options(&a, "full")).expect("json");
        match std::fs::read_to_string(&stamp) {
            Ok(k) if k == key => {}
            Ok(_) => {
                let _ = std::fs::remove_dir_all(&work);
            }
            // A work folder from before stamps: kept.
            Err(_) => {}
        }
        std::fs::create_dir_all(&work).unwrap();
        std::fs::write(&stamp, &key).unwrap();
        let mvs_done = work.join("shared-mvs");
        if let Some(from) = &a.mvs_from {
            assert!(
                from.join("fused.ply").is_file(),
                "--mvs-from {}: no fused.ply",
                from.display()
            );
            let _ = std::fs::remove_dir_all(&mvs_done);
            copy_dir(from, &mvs_done);
        }
        let mut rows: Vec<Row> = Vec::new();
        // The variants that make the shared stages go first.
        let mut order: Vec<&str> = a.variants.iter().map(String::as_str).collect();
        order.sort_by_key(|v| match *v {
            "mvs-only" => 0,
            "full" => 1,
            _ => 2,
        });
        for variant in order {
            let opts = options(&a, variant);
            let out = work.join(variant);
            let _ = std::fs::remove_dir_all(&out);
            let pipeline = Pipeline::reconstruct(&opts);
            let stages: Vec<StageId> = pipeline.stages().collect();
            let mut resume = None;
            if stages.contains(&StageId::Mvs) && mvs_done.join("fused.ply").exists() {
                copy_dir(&mvs_done, &out.join("mvs"));
                resume = Some(StageId::Mvs);
            }
            // `tsdf` meshes the full variant's model; the others reuse only what was given.
            let given = |v: &str| {
                a.train_from
                    .iter()
                    .find(|(k, _)| k == v)
                    .map(|(_, d)| d.clone())
            };
            let reused = match variant {
                "tsdf" => Some(given("full").unwrap_or_else(|| work.join("full/train"))),
                v => given(v),
            };
            if let Some(dir) = reused.filter(|d| d.join("splats.ply").is_file()) {
                copy_dir(&dir, &out.join("train"));
                resume = Some(StageId::Train);
            }
            let t = std::time::Instant::now();
            let result = pipeline
                .run(&capture, &out, resume, &mut |_| {})
                .unwrap_or_else(|e| panic!("{label} {variant}: {e}"));
            let seconds = t.elapsed().as_secs_f64();
            if stages.contains(&StageId::Mvs) && !mvs_done.exists() {
                copy_dir(&out.join("mvs"), &mvs_done);
            }
            let mesh = out.join("mesh.ply");
            let eval = common::run_eval(
                "evaluate",
                &[
                    "--dataset",
                    dataset.to_str().unwrap(),
                    "--mesh",
                    mesh.to_str().unwrap(),
                ],
                &out.join("eval.json"),
            );
            let renders_dir = out.join("train/renders");
            let renders = if renders_dir.is_dir() {
                common::run_eval(
                    "score-renders",
                    &[
                        "--dataset",
                        dataset.to_str().unwrap(),
                        "--renders",
                        renders_dir.to_str().unwrap(),
                    ],
                    &out.join("renders.json"),
                )
            } else {
                serde_json::Value::Null
            };
            let m = result.metrics;
            println!(
                "{label} {variant}: {eval} | renders {renders} | stages {:?} | {:.1} s (resumed after {:?})",
                m.stage_seconds, seconds, resume
            );
            rows.push(Row {
                variant: variant.to_owned(),
                eval,
                renders,
                metrics: m,
                seconds,
            });
        }
        println!(
            "\n{label} (preset {}, max size {:?}, iterations {:?}):\n",
            a.preset, a.max_size, a.iterations
        );
        println!(
            "| variant | accuracy | completeness | Chamfer | F-score | MAE | RMSE | faces | held-out PSNR | SSIM | mvs s | train s | fuse s | mesh s | refine s |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &rows {
            // Four significant digits: bunny's distances are ~1e-3, monastery's ~1e-1.
            let f = |k: &str| r.eval[k].as_f64().map_or("–".to_owned(), significant);
            let st = |k: &str| {
                r.metrics
                    .stage_seconds
                    .get(k)
                    .map_or("–".to_owned(), |x| format!("{x:.0}"))
            };
            let psnr = r.renders["psnr"]
                .as_f64()
                .map_or("–".to_owned(), |x| format!("{x:.2}"));
            let ssim = r.renders["ssim"]
                .as_f64()
                .map_or("–".to_owned(), |x| format!("{x:.3}"));
            // The scored mesh's faces (after the refine stage, which subdivides), not the
            // graph cut's.
            let faces = r.eval["faces"]
                .as_u64()
                .unwrap_or_else(|| r.metrics.mesh.as_ref().map_or(0, |m| m.faces as u64));
            println!(
                "| {} | {} | {} | {} | {} | {} | {} | {faces} | {psnr} | {ssim} | {} | {} | {} | {} | {} |",
                r.variant,
                f("accuracy"),
                f("completeness"),
                f("chamfer"),
                f("fscore"),
                f("mae"),
                f("rmse"),
                st("mvs"),
                st("train"),
                st("fuse"),
                st("mesh"),
                st("refine"),
            );
        }
        let total: f64 = rows.iter().map(|r| r.seconds).sum();
        println!("\n{label}: {total:.0} s in all");
    }
}

/// `x` with four significant digits, without an exponent.
fn significant(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let decimals = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.decimals$}")
}
