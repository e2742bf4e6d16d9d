//! The trainer end to end on a capture written to disk (a textured plane before a sky): it
//! recovers the plane's depth and raises the held-out PSNR, a resumed run continues from its
//! checkpoint, and `comvs train` writes what it documents and refuses bad input.

mod plane_capture;
mod splat_scene;

use std::path::Path;
use std::process::Command;

use comvs_core::formats::pfm::read_pfm;
use comvs_core::options::{InitMethod, TrainOptions};
use comvs_core::scene::Capture;
use comvs_worker::splat::densify::STATS_PER_SPLAT;
use comvs_worker::splat::train::{Start, TrainError, TrainOutput, train};
use splat_scene::gpu;

fn options(iterations: u32) -> TrainOptions {
    let mut o = TrainOptions::fast();
    o.iterations = iterations;
    o.max_size = 64;
    o.sh_degree = 0;
    o.test_every = 3;
    o.log_every = 25;
    o.checkpoint_every = 0;
    o.densify.from = 50;
    o.densify.until = 200;
    o.densify.every = 50;
    o.densify.opacity_reset_every = 0;
    o.loss.depth_normal_from = 100;
    o.loss.multiview_from = 150;
    o
}

fn quiet(_: f64, _: String) {}

/// [`train`] on the shared device with [`sources`], no refiner, no progress or checkpoint
/// reports.
fn train_quietly(
    capture: &Capture,
    opts: &TrainOptions,
    start: Start<'_>,
    out: &Path,
) -> Result<TrainOutput, TrainError> {
    train(
        gpu(),
        capture,
        opts,
        &sources(capture),
        start,
        out,
        None,
        &mut quiet,
        &mut |_| {},
    )
}

/// Every other view as a source, nearest first (the plane's views are in a row).
fn sources(capture: &Capture) -> Vec<Vec<usize>> {
    let n = capture.images.len();
    (0..n)
        .map(|i| {
            let mut s: Vec<usize> = (0..n).filter(|&j| j != i).collect();
            s.sort_by_key(|&j| (j as isize - i as isize).abs());
            s
        })
        .collect()
}

/// Share of the held-out pixels on the textured plane whose rendered depth is within 1 %.
fn depth_within_1pct(capture_views: &[comvs_core::scene::ViewGeometry], renders: &Path) -> f64 {
    let (mut good, mut total) = (0usize, 0usize);
    for (i, v) in capture_views.iter().enumerate() {
        let path = renders.join(format!("{i:04}.depth.pfm"));
        if !path.exists() {
            continue;
        }
        let d = read_pfm(&path).unwrap();
        for y in 2..v.height - 2 {
            for x in 2..v.width - 2 {
                // The plane's own border is a depth edge: leave its rim out.
                let ring = [(x, y), (x - 2, y), (x + 2, y), (x, y - 2), (x, y + 2)];
                if ring
                    .iter()
                    .any(|&(u, w)| plane_capture::plane_depth(v, u, w).is_none())
                {
                    continue;
                }
                let truth = plane_capture::DEPTH;
                let got = d.data[(y * v.width + x) as usize] as f64;
                total += 1;
                if (got - truth).abs() <= 0.01 * truth {
                    good += 1;
                }
            }
        }
    }
    assert!(total > 500, "only {total} plane pixels held out");
    good as f64 / total as f64
}

#[test]
fn training_a_textured_plane_recovers_its_depth_and_raises_held_out_psnr() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    let views = plane_capture::write_capture(&root, 6, 64, 48);
    let capture = Capture::open(&root).unwrap();
    let cloud = plane_capture::fused_points(0.08);
    let out = dir.path().join("train");
    let opts = options(300);
    let result = train_quietly(&capture, &opts, Start::Init(Some(&cloud)), &out).unwrap();
    let m = &result.metrics;
    eprintln!(
        "plane: held-out PSNR {:.2} -> {:.2} dB, SSIM {:.3}, {} splats, {:.3} s/iteration",
        m.held_out_psnr_initial,
        m.held_out_psnr,
        m.held_out_ssim,
        m.splats,
        m.seconds_per_iteration
    );
    assert_eq!(m.held_out_views, 2);
    assert!(
        m.held_out_psnr > m.held_out_psnr_initial + 3.0,
        "{:.2} -> {:.2}",
        m.held_out_psnr_initial,
        m.held_out_psnr
    );
    assert!(m.held_out_psnr > 25.0, "{:.2}", m.held_out_psnr);
    let share = depth_within_1pct(&views, &out.join("renders"));
    eprintln!(
        "plane: {:.1} % of held-out plane pixels within 1 % depth",
        100.0 * share
    );
    assert!(share >= 0.9, "{share}");
    // The outputs are there and the curve is logged.
    for f in [
        "splats.ply",
        "metrics.json",
        "renders/0000.png",
        "renders/0003.normal.pfm",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_eq!(m.curve.len(), 300 / 25);
    assert!(m.curve.iter().all(|c| c.total.is_finite()));
    // The multi-view terms ran from their iteration on.
    let last = m.curve.last().unwrap();
    assert!(
        last.multiview_geometric > 0.0 && last.multiview_photometric > 0.0,
        "{last:?}"
    );
    assert!(m.curve[0].multiview_geometric == 0.0);
    assert!(!m.densify.is_empty());
    assert!(m.splats <= opts.max_splats);
}

#[test]
fn a_resumed_run_continues_from_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    plane_capture::write_capture(&root, 6, 48, 36);
    let capture = Capture::open(&root).unwrap();
    let cloud = plane_capture::fused_points(0.1);
    let out = dir.path().join("train");
    let mut opts = options(100);
    // Between the densifications at 50 and 100: the statistics gathered since 50 must carry
    // over into the resumed run.
    opts.checkpoint_every = 75;
    let mut checkpoints = Vec::new();
    let first = train(
        gpu(),
        &capture,
        &opts,
        &sources(&capture),
        Start::Init(Some(&cloud)),
        &out,
        None,
        &mut quiet,
        &mut |files| checkpoints.push(files),
    )
    .unwrap();
    assert_eq!(checkpoints.len(), 1, "one checkpoint at iteration 75");
    assert!(checkpoints[0].iter().all(|f| out.join(f).is_file()));
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("checkpoint/state.json")).unwrap()).unwrap();
    let splats = state["splats"].as_u64().unwrap() as usize;
    let stats: Vec<f32> = std::fs::read(out.join("checkpoint/stats.bin"))
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert_eq!(
        stats.len(),
        STATS_PER_SPLAT * splats,
        "three statistics a splat"
    );
    assert!(
        stats.iter().all(|s| s.is_finite() && *s >= 0.0) && stats.iter().any(|s| *s > 0.0),
        "25 iterations of view-space gradients since the densification at 50"
    );
    // The absolute gradient's sum is at least the plain gradient's, splat by splat.
    assert!(
        stats
            .chunks_exact(STATS_PER_SPLAT)
            .all(|s| s[1] >= s[0] * (1.0 - 1e-4)),
        "a sum of norms of absolute values is at least the norm of the sum"
    );
    // A new run from that checkpoint does iterations 76–100 only, and densifies at 100.
    let resumed = train_quietly(
        &capture,
        &opts,
        Start::Resume(&out),
        &dir.path().join("again"),
    )
    .unwrap();
    let m = &resumed.metrics;
    assert_eq!(m.resumed_from, Some(75));
    assert_eq!(
        m.densify.last().map(|d| d.iteration),
        Some(100),
        "{:?}",
        m.densify
    );
    let iterations: Vec<u32> = m.curve.iter().map(|c| c.iteration).collect();
    assert_eq!(iterations, [25, 50, 75, 100], "the curve carries on");
    assert!(
        (m.held_out_psnr - first.metrics.held_out_psnr).abs() < 3.0,
        "{} vs {}",
        m.held_out_psnr,
        first.metrics.held_out_psnr
    );
    // The checkpoint carries the seconds per iteration so far, and a resume with nothing
    // left to run keeps that figure rather than reporting 0.
    let rate = state["metrics"]["seconds_per_iteration"].as_f64().unwrap();
    assert!(rate > 0.0, "{rate}");
    let mut done = opts.clone();
    done.iterations = 75;
    let idle = train_quietly(
        &capture,
        &done,
        Start::Resume(&out),
        &dir.path().join("idle"),
    )
    .unwrap();
    assert_eq!(idle.metrics.seconds_per_iteration, rate);
    // Wall seconds add up across a resume: the checkpoint holds those of iterations 1–75,
    // and the resumed runs report them plus their own.
    let before = state["metrics"]["seconds"].as_f64().unwrap();
    assert!(before > 0.0 && before < first.metrics.seconds, "{before}");
    assert!(idle.metrics.seconds > before, "{}", idle.metrics.seconds);
    assert!(m.seconds > before, "{} vs {before}", m.seconds);
    // It also keeps the trained background colour (not the borders' mean it starts from),
    // so its renders are the checkpoint's model's.
    let saved: Vec<f32> = state["background"]
        .as_array()
        .expect("the checkpoint holds the background")
        .iter()
        .map(|c| c.as_f64().unwrap() as f32)
        .collect();
    assert_eq!(idle.metrics.background.to_vec(), saved);
    // A checkpoint from other options is refused with the reason.
    let mut other = opts.clone();
    other.sh_degree = 2;
    let e = train_quietly(
        &capture,
        &other,
        Start::Resume(&out),
        &dir.path().join("bad"),
    )
    .err()
    .expect("refused");
    assert!(matches!(e, TrainError::Checkpoint { .. }), "{e}");
    assert!(e.is_bad_input());
}

#[test]
fn bad_starts_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    plane_capture::write_capture(&root, 4, 32, 24);
    let capture = Capture::open(&root).unwrap();
    let opts = options(5);
    let empty = comvs_core::data::PointCloud::default();
    let e = train_quietly(
        &capture,
        &opts,
        Start::Init(Some(&empty)),
        &dir.path().join("a"),
    )
    .err()
    .unwrap();
    assert!(
        e.is_bad_input() && e.to_string().contains("no points"),
        "{e}"
    );
    let mut nan = plane_capture::fused_points(0.2);
    nan.normals[3] = [f32::NAN, 0.0, -1.0];
    let e = train_quietly(
        &capture,
        &opts,
        Start::Init(Some(&nan)),
        &dir.path().join("b"),
    )
    .err()
    .unwrap();
    assert!(
        e.to_string().contains("point 3 has no usable normal"),
        "{e}"
    );
    let all_held_out = TrainOptions {
        test_every: 1,
        init: InitMethod::Sfm,
        ..options(5)
    };
    let e = train_quietly(
        &capture,
        &all_held_out,
        Start::Init(None),
        &dir.path().join("c"),
    )
    .err()
    .unwrap();
    assert!(matches!(e, TrainError::NoViews(_)), "{e}");
}

#[test]
fn comvs_train_writes_its_outputs_and_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    plane_capture::write_capture(&root, 6, 48, 36);
    let out = dir.path().join("out");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_comvs"))
            .arg("train")
            .arg(&root)
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "--out",
        out.to_str().unwrap(),
        "--init",
        "sfm",
        "--preset",
        "fast",
        "--iterations",
        "40",
        "--max-size",
        "48",
        "--option",
        "train.test_every=3",
        "--option",
        "train.log_every=20",
        "--option",
        "train.checkpoint_every=20",
    ]);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    assert!(text.contains("40 iterations on 4 views at 48x36"), "{text}");
    assert!(text.contains("held-out PSNR"), "{text}");
    // stderr is a pipe here, not a terminal: the progress comes as plain lines.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with('[') && l.contains(" s] train ") && l.contains(" %  ")),
        "{stderr}"
    );
    for f in [
        "splats.ply",
        "metrics.json",
        "renders/0000.png",
        "renders/0000.depth.pfm",
        "renders/0003.normal.pfm",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["options"]["init"], "sfm");
    assert_eq!(m["curve"].as_array().unwrap().len(), 2);
    for key in ["render", "losses", "backward", "optimizer"] {
        assert!(m["phase_seconds"][key].as_f64().unwrap() > 0.0, "{key}");
    }

    // --resume (and --points) relative to the working directory, not to --out: the run
    // continues from the checkpoint at 20.
    let o = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .current_dir(dir.path())
        .args([
            "train", "capture", "--out", "again", "--resume", "out", "--init", "sfm",
        ])
        .args(["--preset", "fast", "--iterations", "40", "--max-size", "48"])
        .args([
            "--option",
            "train.test_every=3",
            "--option",
            "train.log_every=20",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("again/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(again["resumed_from"], 20);
    assert_eq!(again["iterations"], 40);

    // Bad input: exit 2 with the reason.
    let missing = dir.path().join("missing.ply");
    let o = run(&[
        "--out",
        dir.path().join("x").to_str().unwrap(),
        "--points",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.ply"));
    let o = run(&[
        "--out",
        dir.path().join("y").to_str().unwrap(),
        "--option",
        "train.sh_degree=7",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("option train.sh_degree"));
    std::fs::remove_file(root.join("images/0002.png")).unwrap();
    let o = run(&[
        "--out",
        dir.path().join("z").to_str().unwrap(),
        "--init",
        "sfm",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("0002.png"));
}

/// The loop's sync points are the documented ones: between two loss read-backs (every
/// `log_every` iterations, no densification, evaluation or checkpoint in between) the device
/// is read back a fixed handful of times — the loss scalars and the intersection counts —
/// however many iterations and renders (training and source views) ran, once every view has
/// had its one exact first render.
#[test]
fn the_training_loop_reads_back_only_at_its_sync_points() {
    let (dir, capture, cloud) = plane_capture::opened_capture(6, 64, 48);
    let mut opts = options(120);
    opts.log_every = 30;
    opts.densify.from = 1000;
    opts.loss.multiview_from = 1;
    // A device of its own: it counts read-backs, which other tests' would disturb.
    let gpu = &comvs_worker::gpu::Gpu::new().unwrap();
    let mut at_log = Vec::new();
    let result = train(
        gpu,
        &capture,
        &opts,
        &sources(&capture),
        Start::Init(Some(&cloud)),
        &dir.path().join("train"),
        None,
        &mut |_, _| at_log.push(gpu.read_backs()),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(at_log.len(), 4, "{at_log:?}");
    // 30 iterations, each rendering a training view and a source view: the first interval
    // holds the views' exact first renders, the later ones only the sync points.
    let later: Vec<u64> = at_log.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(later.iter().all(|&d| d == later[0]), "{at_log:?}");
    assert!(later[0] <= 3, "{} read-backs per 30 iterations", later[0]);
    assert!(
        at_log[0] > later[0],
        "the first renders were exact: {at_log:?}"
    );
    assert_eq!(result.metrics.intersection_overflows, 0);
}

/// A refiner that counts, per round, the rendered pixels opaque enough to seed.
struct CountingRefiner<'g> {
    gpu: &'g comvs_worker::gpu::Gpu,
    opaque: usize,
    pixels: usize,
    rounds: usize,
}

impl comvs_worker::splat::train::DepthRefiner for CountingRefiner<'_> {
    fn seed(
        &mut self,
        _view: usize,
        image: &comvs_worker::gpu::GpuBuffer<f32>,
    ) -> Result<(), comvs_worker::splat::train::RefineError> {
        use comvs_worker::splat::render::{OUT_STRIDE, channel};
        let img = self.gpu.read_back(image)?;
        self.pixels += img.len() / OUT_STRIDE;
        self.opaque += img
            .chunks_exact(OUT_STRIDE)
            .filter(|p| p[channel::ALPHA] >= 0.5)
            .count();
        Ok(())
    }

    fn refine(
        &mut self,
    ) -> Result<comvs_worker::splat::train::Refined, comvs_worker::splat::train::RefineError> {
        self.rounds += 1;
        Ok(comvs_worker::splat::train::Refined {
            targets: Vec::new(),
            pixels_seeded: self.opaque,
        })
    }
}

/// A PatchMatch round that falls on an opacity reset's iteration (the paper's schedule puts
/// its rounds at 3k, 6k, 9k and 12k and a reset every 3k) renders the model as trained, not
/// the reset one, whose Gaussians are all but transparent and would seed next to nothing.
#[test]
fn a_round_on_a_reset_iteration_sees_the_trained_opacities() {
    let (dir, capture, cloud) = plane_capture::opened_capture(6, 64, 48);
    let mut opts = options(60);
    opts.densify.from = 1000;
    opts.densify.opacity_reset_every = 40;
    opts.loss.patchmatch_from = 40;
    opts.refine.every = 0;
    opts.refine.until = 40;
    assert!(opts.refine_round_after(40));
    let mut refiner = CountingRefiner {
        gpu: gpu(),
        opaque: 0,
        pixels: 0,
        rounds: 0,
    };
    let result = train(
        gpu(),
        &capture,
        &opts,
        &sources(&capture),
        Start::Init(Some(&cloud)),
        &dir.path().join("train"),
        Some(&mut refiner),
        &mut quiet,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(refiner.rounds, 1);
    let share = refiner.opaque as f64 / refiner.pixels as f64;
    eprintln!(
        "round at the reset: {:.1} % of pixels opaque enough to seed",
        100.0 * share
    );
    assert!(share > 0.3, "{share}: the round saw the reset model");
    assert_eq!(result.metrics.refinement[0].pixels_seeded, refiner.opaque);
}

/// The held-out curve's point on an opacity reset's iteration scores the model as trained, not
/// the reset one (the fast schedule evaluates every 300 iterations, where it also resets: its
/// whole curve read 9–10 dB).
#[test]
fn a_held_out_point_on_a_reset_iteration_scores_the_trained_model() {
    let (dir, capture, cloud) = plane_capture::opened_capture(6, 64, 48);
    let mut opts = options(60);
    opts.densify.from = 1000;
    opts.densify.opacity_reset_every = 40;
    opts.eval_every = 20;
    let result = train_quietly(
        &capture,
        &opts,
        Start::Init(Some(&cloud)),
        &dir.path().join("train"),
    )
    .unwrap();
    let m = &result.metrics;
    let at = |i: u32| m.held_out_curve.iter().find(|(j, _)| *j == i).unwrap().1;
    eprintln!(
        "held-out PSNR: {:.1} at the start, {:.1} at 20, {:.1} at the reset (40), {:.1} at 60",
        m.held_out_psnr_initial,
        at(20),
        at(40),
        at(60)
    );
    assert!(
        at(40) > at(20) - 0.5,
        "the point at the reset scored the reset model"
    );
    assert!(at(40) > m.held_out_psnr_initial + 3.0);
}
