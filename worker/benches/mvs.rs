//! MVS benchmark on the shared datasets with ground truth (not a timed test):
//!
//! ```text
//! cargo bench -p comvs-worker --bench mvs -- [--dataset bunny|monastery|PATH]... [--preset paper|fast] [--max-size N]
//! ```
//!
//! Per dataset: per-view PatchMatch time; depth accuracy of the filtered maps against
//! `gt/depth` (share of valid pixels within 1 % relative error, median relative error, share of
//! evaluated pixels left valid — evaluated pixels are the mask's for object scenes, every pixel
//! with ground truth for aerial ones); and fused-point accuracy from `../shared/eval/evaluate`.

use std::path::{Path, PathBuf};

use comvs_core::data::DepthMap;
use comvs_core::options::PatchMatchOptions;
use comvs_core::scene::Capture;
use comvs_worker::gpu::Gpu;
use comvs_worker::mvs::patchmatch::MvsView;

struct Args {
    datasets: Vec<String>,
    preset: String,
    max_size: Option<u32>,
    /// Use only the first N views (a quicker run on a slow machine).
    views: Option<usize>,
}

fn parse_args() -> Args {
    let mut a = Args {
        datasets: Vec::new(),
        preset: "paper".into(),
        max_size: None,
        views: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--dataset" => a.datasets.push(it.next().expect("--dataset NAME")),
            "--preset" => a.preset = it.next().expect("--preset NAME"),
            "--max-size" => {
                a.max_size = Some(it.next().expect("--max-size N").parse().expect("number"))
            }
            "--views" => a.views = Some(it.next().expect("--views N").parse().expect("number")),
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    if a.datasets.is_empty() {
        a.datasets = vec!["bunny".into(), "monastery".into()];
    }
    a
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

struct DepthScore {
    evaluated: usize,
    valid: usize,
    within_1pct: usize,
    rel_errors: Vec<f32>,
}

struct GroundTruth {
    /// Per view: depth (0 = none) at the map's resolution, and whether the pixel is evaluated.
    depth: Vec<Vec<f32>>,
    evaluated: Vec<Vec<bool>>,
}

fn load_ground_truth(
    dir: &Path,
    capture: &Capture,
    sizes: &[(u32, u32)],
    depth_scale: f64,
    object: bool,
) -> GroundTruth {
    let mut gt = GroundTruth {
        depth: Vec::new(),
        evaluated: Vec::new(),
    };
    for (i, &(w, h)) in sizes.iter().enumerate() {
        let stem = Path::new(&capture.images[i].name)
            .file_stem()
            .unwrap()
            .to_str()
            .unwrap()
            .to_owned();
        let img = image::open(dir.join("gt/depth").join(format!("{stem}.png")))
            .expect("gt depth")
            .to_luma16();
        let mask = if object {
            image::open(dir.join("masks").join(&capture.images[i].name))
                .ok()
                .map(|m| m.to_luma8())
        } else {
            None
        };
        let f = img.width() / w;
        assert!(
            f >= 1 && img.width() == w * f,
            "ground truth {}x{} vs map {w}x{h}: use an integer downscale",
            img.width(),
            img.height()
        );
        let mut depth = vec![0.0f32; (w * h) as usize];
        let mut eval = vec![false; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                // Mean of the f×f ground-truth block (exact when f = 1).
                let (mut sum, mut n, mut in_mask) = (0.0, 0, mask.is_none());
                for dy in 0..f {
                    for dx in 0..f {
                        let v = img.get_pixel(x * f + dx, y * f + dy).0[0];
                        if v > 0 {
                            sum += v as f64 / depth_scale;
                            n += 1;
                        }
                        if let Some(mk) = &mask {
                            in_mask |= mk.get_pixel(x * f + dx, y * f + dy).0[0] >= 128;
                        }
                    }
                }
                if n == f * f {
                    depth[(y * w + x) as usize] = (sum / n as f64) as f32;
                    eval[(y * w + x) as usize] = in_mask;
                }
            }
        }
        gt.depth.push(depth);
        gt.evaluated.push(eval);
    }
    gt
}

fn score(maps: &[Option<DepthMap>], gt: &GroundTruth) -> DepthScore {
    let mut s = DepthScore {
        evaluated: 0,
        valid: 0,
        within_1pct: 0,
        rel_errors: Vec::new(),
    };
    for (i, m) in maps.iter().enumerate() {
        let Some(m) = m else { continue };
        for p in 0..m.len() {
            if !gt.evaluated[i][p] {
                continue;
            }
            s.evaluated += 1;
            let (d, t) = (m.depth[p], gt.depth[i][p]);
            if d > 0.0 {
                s.valid += 1;
                let e = (d - t).abs() / t;
                s.rel_errors.push(e);
                if e <= 0.01 {
                    s.within_1pct += 1;
                }
            }
        }
    }
    s.rel_errors.sort_by(f32::total_cmp);
    s
}

fn describe(s: &DepthScore) -> String {
    let median = s
        .rel_errors
        .get(s.rel_errors.len() / 2)
        .copied()
        .unwrap_or(f32::NAN);
    format!(
        "within 1 %: {:.1} % of valid pixels; median relative error {:.4} %; valid after filtering {:.1} % of {} evaluated pixels",
        100.0 * s.within_1pct as f64 / s.valid.max(1) as f64,
        100.0 * median,
        100.0 * s.valid as f64 / s.evaluated.max(1) as f64,
        s.evaluated
    )
}

/// Seeds from ground truth: depth × (1 ± `noise`), normals from the depth's neighbours.
/// Ground truth with relative depth noise as seeds: trusted (cost 0, so each supports its
/// neighbours' geometric term), unseeded outside the view's depth range.
fn noisy_seeds(gt: &GroundTruth, views: &[MvsView], noise: f64) -> Vec<Option<DepthMap>> {
    let mut rng = comvs_core::testing::Rng::new(99);
    views
        .iter()
        .zip(&gt.depth)
        .map(|(v, depth)| {
            let (w, h) = (v.geometry.width, v.geometry.height);
            let k = v.geometry.intrinsics;
            let mut m = DepthMap::empty(w, h);
            let at = |x: u32, y: u32| {
                let d = depth[(y * w + x) as usize] as f64;
                let r = k.unproject(x as f64 + 0.5, y as f64 + 0.5);
                (d, [r[0] * d, r[1] * d, d])
            };
            for y in 0..h.saturating_sub(1) {
                for x in 0..w.saturating_sub(1) {
                    let (d, p) = at(x, y);
                    let (dx, px) = at(x + 1, y);
                    let (dy, py) = at(x, y + 1);
                    if d <= 0.0 || dx <= 0.0 || dy <= 0.0 {
                        continue;
                    }
                    let u = [px[0] - p[0], px[1] - p[1], px[2] - p[2]];
                    let t = [py[0] - p[0], py[1] - p[1], py[2] - p[2]];
                    let mut n = [
                        u[1] * t[2] - u[2] * t[1],
                        u[2] * t[0] - u[0] * t[2],
                        u[0] * t[1] - u[1] * t[0],
                    ];
                    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                    if l == 0.0 {
                        continue;
                    }
                    if n[0] * p[0] + n[1] * p[1] + n[2] * p[2] > 0.0 {
                        n = n.map(|c| -c);
                    }
                    let i = (y * w + x) as usize;
                    let noisy = (d * (1.0 + noise * (2.0 * rng.f64() - 1.0))) as f32;
                    if noisy < v.depth_range.0 || noisy > v.depth_range.1 {
                        continue;
                    }
                    m.depth[i] = noisy;
                    m.normal[i] = n.map(|c| (c / l) as f32);
                    m.cost[i] = 0.0;
                }
            }
            Some(m)
        })
        .collect()
}

fn main() {
    let args = parse_args();
    let gpu = Gpu::new().expect("GPU or lavapipe");
    println!(
        "adapter: {} ({:?})",
        gpu.adapter.name, gpu.adapter.device_type
    );
    for name in &args.datasets {
        let dir = comvs_core::testing::bench_dataset(name);
        let meta: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("meta.json")).expect("meta.json"),
        )
        .expect("json");
        let depth_scale = meta["depth_scale"].as_f64().expect("depth_scale");
        let object = meta["kind"].as_str() == Some("object");
        let mut capture = Capture::open(&dir).unwrap_or_else(|e| panic!("{e}"));
        if let Some(n) = args.views {
            // Keep the first n views (by IMAGE_ID) and the tracks among them.
            capture.images.truncate(n);
            for p in capture.points.iter_mut() {
                p.views.retain(|&v| (v as usize) < n);
            }
            capture.points.retain(|p| p.views.len() >= 2);
        }
        let mut opts = PatchMatchOptions::preset(&args.preset).expect("preset");
        // Default: the dataset's native size, so ground-truth pixels line up exactly.
        opts.max_size = args.max_size.unwrap_or_else(|| {
            capture
                .cameras
                .iter()
                .map(|c| c.width.max(c.height))
                .max()
                .unwrap()
        });
        let out = repo()
            .join("target/bench-mvs")
            .join(dir.file_name().unwrap());
        let _ = std::fs::remove_dir_all(&out);
        let result = comvs_worker::mvs::run::run(&gpu, &capture, &opts, &out, &mut |_, _, _| {})
            .expect("mvs");
        let m = &result.metrics;

        let sizes: Vec<(u32, u32)> = capture
            .views(opts.max_size)
            .iter()
            .map(|g| (g.width, g.height))
            .collect();
        let gt = load_ground_truth(&dir, &capture, &sizes, depth_scale, object);
        let cold = score(&result.maps, &gt);

        // Seeded refinement from ground truth + 2 % noise, filtered the same way.
        let pm = comvs_worker::mvs::patchmatch::PatchMatch::new(&gpu).unwrap();
        let geometries = capture.views(opts.max_size);
        let selection = comvs_worker::mvs::view_selection::select_source_views(
            &capture,
            &geometries,
            &comvs_core::options::ViewSelectionOptions {
                max_source_views: opts.max_source_views,
                ..Default::default()
            },
        );
        let views = pm
            .prepare(&capture, &selection, &opts, &mut |_, _, _| {})
            .unwrap();
        let seeds = noisy_seeds(&gt, &views, 0.02);
        let seed_score = score(&seeds, &gt);
        let t = std::time::Instant::now();
        let mut refined = pm.refine(&views, &seeds, &opts, &mut |_, _, _| {}).unwrap();
        let refine_s = t.elapsed().as_secs_f64();
        let sources: Vec<Vec<usize>> = views.iter().map(|v| v.sources.clone()).collect();
        let masks: Vec<Option<Vec<u8>>> = views.iter().map(|v| v.mask.clone()).collect();
        let ranges: Vec<(f32, f32)> = views.iter().map(|v| v.depth_range).collect();
        comvs_worker::mvs::filter::filter_maps(
            &mut refined,
            &geometries,
            &sources,
            &masks,
            &ranges,
            &opts.filter,
        );
        let seeded = score(&refined, &gt);

        println!(
            "\n== {name} ({} views, preset {}, max size {})",
            m.views, args.preset, opts.max_size
        );
        println!(
            "patchmatch          {:.2} s per view ({:.1} s total), total {:.1} s",
            m.timings.per_view_s, m.timings.patchmatch_s, m.timings.total_s
        );
        println!(
            "filter / fusion     {:.2} s / {:.2} s",
            m.timings.filter_s, m.timings.fusion_s
        );
        println!(
            "depth, cold run ({})  {}",
            if object {
                "masked pixels"
            } else {
                "all pixels"
            },
            describe(&cold)
        );
        println!("seed (truth ± 2 %)   {}", describe(&seed_score));
        println!("depth, seeded refine {}", describe(&seeded));
        println!(
            "seeded refine        {:.1} s vs cold PatchMatch {:.1} s: {:.1}x faster",
            refine_s,
            m.timings.patchmatch_s,
            m.timings.patchmatch_s / refine_s
        );
        println!(
            "fused points        {} (mean {:.2} views each)",
            m.points_fused, m.mean_views_per_point
        );
        let evaluate = repo().join("../shared/eval/evaluate");
        if evaluate.exists() {
            let json = out.join("eval.json");
            let status = std::process::Command::new(&evaluate)
                .args([
                    "--dataset",
                    dir.to_str().unwrap(),
                    "--mesh",
                    out.join("fused.ply").to_str().unwrap(),
                    "--json",
                    json.to_str().unwrap(),
                ])
                .stdout(std::process::Stdio::null())
                .status()
                .expect("run evaluator");
            if status.success() {
                let e: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
                println!(
                    "evaluator           accuracy {:.5}, completeness {:.5}, chamfer {:.5}, F-score {:.3} (tau {:.4})",
                    e["accuracy"].as_f64().unwrap_or(f64::NAN),
                    e["completeness"].as_f64().unwrap_or(f64::NAN),
                    e["chamfer"].as_f64().unwrap_or(f64::NAN),
                    e["fscore"].as_f64().unwrap_or(f64::NAN),
                    e["tau"].as_f64().unwrap_or(f64::NAN)
                );
            } else {
                println!("evaluator failed: {status}");
            }
        }
    }
}
