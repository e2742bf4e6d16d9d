//! Training benchmark (not a timed test): three variants side by side on captures with
//! ground truth,
//!
//! ```text
//! cargo bench -p comvs-worker --bench train -- [--dataset NAME|PATH]... [--preset fast|paper]
//!     [--iterations N] [--max-size N] [--variants mvs,sfm,colour] [--option KEY=VALUE]...
//!     [--profile-kernels]
//! cargo bench -p comvs-worker --bench train -- --cost [--dataset NAME|PATH]... [--preset P]
//!     [--iterations N] [--repeats R] [--from-checkpoint DIR]
//! ```
//!
//! - `mvs`: MVS initialisation, all of PGSR's losses (the default `comvs train`);
//! - `sfm`: SfM initialisation, the same losses (the paper's initialisation ablation);
//! - `colour`: SfM initialisation, colour losses only (plain 3DGS).
//!
//! MVS runs once per dataset (fast preset, into `target/bench-train/NAME/shared-mvs/`). Each variant
//! trains into `target/bench-train/NAME/VARIANT/` and is scored by
//! `../shared/eval/score-renders` from its `renders/` (held-out PSNR, SSIM, share of masked
//! pixels within 1 % depth, median relative depth error). Printed: those, the splat count,
//! seconds per iteration by phase, the held-out PSNR curve, and the first iteration at which
//! the MVS variant reached the SfM variant's final PSNR. `--profile-kernels` times every kernel
//! of the timed iterations with timestamp queries (`COMVS_PROFILE_KERNELS`) and prints the
//! longest.
//!
//! `--cost` measures what the planar losses cost like for like (the trainer issue's ≤ 1.6×
//! target): the same Gaussians (the shared MVS points, or the model in `DIR/checkpoint/` with
//! `--from-checkpoint DIR`) train N more iterations (default 30) twice, once with every
//! planar term from the first iteration (L_s, L_dn, the multi-view L_pc and L_gc against a
//! second, forward-only render) and once with the colour losses only; neither densifies or
//! runs PatchMatch rounds. The two alternate R times (default 3); printed per run: seconds
//! per iteration and the device time of the timed iterations' kernels, then the ratios'
//! median.

use std::path::{Path, PathBuf};
use std::process::Command;

use comvs_core::options::PipelineOptions;
use comvs_core::scene::Capture;
use comvs_worker::pipeline::Pipeline;
use comvs_worker::splat::train::TrainMetrics;

struct Args {
    datasets: Vec<String>,
    preset: String,
    iterations: Option<u32>,
    max_size: Option<u32>,
    variants: Vec<String>,
    /// Pipeline options applied to every variant (before the variant's own).
    options: Vec<String>,
    /// `--cost`: the planar losses' cost against colour only, like for like.
    cost: bool,
    repeats: u32,
    from_checkpoint: Option<PathBuf>,
}

fn args() -> Args {
    let mut a = Args {
        datasets: Vec::new(),
        preset: "fast".into(),
        iterations: None,
        max_size: None,
        variants: vec!["mvs".into(), "sfm".into(), "colour".into()],
        options: Vec::new(),
        cost: false,
        repeats: 3,
        from_checkpoint: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--dataset" => a.datasets.push(it.next().expect("--dataset NAME")),
            "--preset" => a.preset = it.next().expect("--preset NAME"),
            "--iterations" => a.iterations = Some(it.next().unwrap().parse().unwrap()),
            "--max-size" => a.max_size = Some(it.next().unwrap().parse().unwrap()),
            "--variants" => a.variants = it.next().unwrap().split(',').map(str::to_owned).collect(),
            "--option" => a.options.push(it.next().expect("--option KEY=VALUE")),
            "--profile-kernels" => profile_kernels(),
            "--cost" => {
                a.cost = true;
                profile_kernels();
            }
            "--repeats" => a.repeats = it.next().unwrap().parse().unwrap(),
            "--from-checkpoint" => {
                a.from_checkpoint = Some(it.next().expect("--from-checkpoint DIR").into())
            }
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    if a.datasets.is_empty() {
        a.datasets = vec!["bunny".into()];
    }
    a
}

/// Times every kernel (timestamp queries) in the runs that follow.
fn profile_kernels() {
    // SAFETY: single-threaded here, before any device or thread exists.
    unsafe { std::env::set_var(comvs_worker::gpu::device::PROFILE_ENV, "1") };
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The weights of PGSR's planar terms: zeroed, the colour losses are plain 3DGS's.
const PLANAR_TERMS: [&str; 4] = [
    "train.loss.flatten",
    "train.loss.depth_normal",
    "train.loss.multiview_geometric",
    "train.loss.multiview_photometric",
];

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
    let iterations = a
        .iterations
        .unwrap_or(if a.preset == "paper" { 30_000 } else { 3000 });
    // The held-out curve's ten points, unless an --option says otherwise.
    pairs.push(("train.eval_every".into(), (iterations / 10).max(1).into()));
    pairs.extend(comvs_core::options::overrides::parse_all(&a.options).expect("--option"));
    pairs.push((
        "train.init".into(),
        if variant == "mvs" { "mvs" } else { "sfm" }.into(),
    ));
    if variant == "colour" {
        // Plain 3DGS: no planar terms, and no PatchMatch rounds or L_pm either.
        pairs.push(("train.loss.patchmatch".into(), 0.0.into()));
        for k in PLANAR_TERMS {
            pairs.push((k.into(), 0.0.into()));
        }
    }
    PipelineOptions::from_pairs(&pairs).expect("bench options")
}

fn score(dataset: &Path, renders: &Path) -> serde_json::Value {
    let json = renders.with_extension("score.json");
    let out = Command::new(repo().join("../shared/eval/score-renders"))
        .args(["--dataset", dataset.to_str().unwrap()])
        .args(["--renders", renders.to_str().unwrap()])
        .args(["--json", json.to_str().unwrap()])
        .output()
        .expect("run ../shared/eval/score-renders");
    if !out.status.success() {
        eprintln!("score-renders: {}", String::from_utf8_lossy(&out.stderr));
        return serde_json::Value::Null;
    }
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap_or_default())
        .unwrap_or(serde_json::Value::Null)
}

fn main() {
    let a = args();
    let base = repo().join("target/bench-train");
    for name in &a.datasets {
        let dataset = comvs_core::testing::bench_dataset(name);
        let label = dataset.file_name().unwrap().to_string_lossy().into_owned();
        let capture = Capture::open(&dataset).expect("capture");
        let work = base.join(&label);
        // Not "mvs": that is the MVS-initialised variant's folder.
        let mvs_dir = work.join("shared-mvs");
        if !mvs_dir.join("fused.ply").exists() {
            let opts = options(&a, "mvs");
            Pipeline::mvs(opts.mvs)
                .run(&capture, &mvs_dir, None, &mut |_| {})
                .expect("MVS");
        }
        if a.cost {
            cost(&a, &label, &capture, &work, &mvs_dir.join("fused.ply"));
            continue;
        }
        let mut finals: Vec<(String, TrainMetrics)> = Vec::new();
        for variant in &a.variants {
            let opts = options(&a, variant);
            let out = work.join(variant);
            let _ = std::fs::remove_dir_all(&out);
            let points = (variant == "mvs").then(|| mvs_dir.join("fused.ply"));
            // The trainer's progress lines (every log_every iterations), timed, on stderr.
            let t = std::time::Instant::now();
            let mut report = |e: comvs_worker::pipeline::Event| {
                if let comvs_worker::pipeline::Event::Progress { message, .. } = e {
                    eprintln!(
                        "[{:.0} s] {label} {variant}: {message}",
                        t.elapsed().as_secs_f64()
                    );
                }
            };
            let result = Pipeline::train(&opts, points, None)
                .run(&capture, &out, None, &mut report)
                .expect("training");
            let m = *result.metrics.train.expect("train metrics");
            let s = score(&dataset, &out.join("renders"));
            let p = &m.phase_seconds;
            println!(
                "{label} {variant}: {} iterations at {}x{}, {} splats; held-out PSNR {:.2} dB (ours) / {} (score-renders), SSIM {:.3} / {}; depth within 1 %: {}, median relative error {}; {:.0} s in all, {:.3} s/iteration (render {:.3}, losses {:.3}, backward {:.3}, optimizer {:.3}; densification {:.1} s in all); {} intersection overflows",
                m.iterations,
                m.width,
                m.height,
                m.splats,
                m.held_out_psnr,
                s["psnr"],
                m.held_out_ssim,
                s["ssim"],
                s["depth_within_1pct"],
                s["depth_median_rel"],
                m.seconds,
                m.seconds_per_iteration,
                p.render,
                p.losses,
                p.backward,
                p.optimizer,
                m.densify_seconds,
                m.intersection_overflows
            );
            println!("  held-out PSNR curve: {:?}", m.held_out_curve);
            if !m.kernel_seconds.is_empty() {
                let total: f64 = m.kernel_seconds.iter().map(|k| k.seconds).sum();
                println!("  device time per timed iteration, {total:.3} s in all kernels:");
                for k in m.kernel_seconds.iter().take(15) {
                    println!(
                        "    {:<40} {:>8.1} ms {:>5.1} % {:>6.1} passes",
                        k.kernel,
                        k.seconds * 1e3,
                        100.0 * k.seconds / total.max(1e-12),
                        k.passes
                    );
                }
            }
            finals.push((variant.clone(), m));
        }
        let get = |v: &str| finals.iter().find(|(n, _)| n == v).map(|(_, m)| m);
        if let (Some(mvs), Some(sfm)) = (get("mvs"), get("sfm")) {
            let reached = mvs
                .held_out_curve
                .iter()
                .find(|(_, p)| *p >= sfm.held_out_psnr)
                .map(|(i, _)| *i);
            println!(
                "{label}: MVS init reached SfM init's final {:.2} dB at iteration {:?} of {}",
                sfm.held_out_psnr, reached, sfm.iterations
            );
        }
    }
}

/// `--cost`: every planar term against colour only, from the same Gaussians, alternating.
fn cost(a: &Args, label: &str, capture: &Capture, work: &Path, points: &Path) {
    let more = a.iterations.unwrap_or(30);
    // The checkpoint's iteration: the runs go on from there.
    let start = a.from_checkpoint.as_ref().map_or(0, |dir| {
        let header: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("checkpoint/state.json"))
                .expect("--from-checkpoint DIR: DIR/checkpoint/state.json"),
        )
        .expect("checkpoint header");
        header["iteration"].as_u64().expect("checkpoint iteration") as u32
    });
    let mut pairs = vec![
        (
            "preset".to_owned(),
            serde_json::Value::from(a.preset.clone()),
        ),
        ("train.iterations".into(), (start + more).into()),
        ("train.log_every".into(), 3.into()),
        ("train.eval_every".into(), 0.into()),
        // No densification, no PatchMatch rounds or L_pm: the Gaussians stay the same.
        ("train.densify.from".into(), 1_000_000_000.into()),
        ("train.densify.until".into(), 1_000_000_000.into()),
        ("train.loss.patchmatch".into(), 0.0.into()),
    ];
    if let Some(m) = a.max_size {
        pairs.push(("max_size".into(), m.into()));
    }
    pairs.extend(comvs_core::options::overrides::parse_all(&a.options).expect("--option"));
    let variant = |planar: bool| {
        let mut p = pairs.clone();
        if planar {
            p.push(("train.loss.multiview_from".into(), 0.into()));
            p.push(("train.loss.depth_normal_from".into(), 0.into()));
        } else {
            for k in PLANAR_TERMS {
                p.push((k.into(), 0.0.into()));
            }
        }
        PipelineOptions::from_pairs(&p).expect("cost options")
    };
    let mut ratios = (Vec::new(), Vec::new());
    for r in 0..a.repeats {
        let run = |planar: bool| {
            let name = if planar { "planar" } else { "colour" };
            let out = work.join(format!("cost-{name}"));
            let _ = std::fs::remove_dir_all(&out);
            let resume = a.from_checkpoint.as_ref().map(|dir| {
                // A resume writes into its folder: each run takes a fresh copy.
                std::fs::create_dir_all(&out).unwrap();
                let status = Command::new("cp")
                    .arg("-r")
                    .arg(dir.join("checkpoint"))
                    .arg(&out)
                    .status();
                assert!(status.is_ok_and(|s| s.success()), "copy the checkpoint");
                out.clone()
            });
            let result = Pipeline::train(&variant(planar), Some(points.to_path_buf()), resume)
                .run(capture, &out, None, &mut |_| {})
                .expect("training");
            let m = *result.metrics.train.expect("train metrics");
            let device: f64 = m.kernel_seconds.iter().map(|k| k.seconds).sum();
            println!(
                "{label} cost, run {}: {name:<6} {} splats, iterations {start}..{}: {:.3} s/iteration, {device:.3} s of kernels per timed iteration",
                r + 1,
                m.splats,
                start + more,
                m.seconds_per_iteration,
            );
            (m.seconds_per_iteration, device)
        };
        let colour = run(false);
        let planar = run(true);
        ratios.0.push(planar.0 / colour.0);
        ratios.1.push(planar.1 / colour.1);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "{label}: every planar loss costs {:.2}x a colour-only iteration (median of {} runs; device time {:.2}x)",
        median(&mut ratios.0),
        a.repeats,
        median(&mut ratios.1)
    );
}
