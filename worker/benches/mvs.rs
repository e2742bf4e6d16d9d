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

use comvs_core::scene::Capture;
use comvs_worker::gpu::Gpu;
use comvs_worker::mvs::patchmatch::PatchMatchOptions;

struct Args {
    datasets: Vec<String>,
    preset: String,
    max_size: Option<u32>,
}

fn parse_args() -> Args {
    let mut a = Args {
        datasets: Vec::new(),
        preset: "paper".into(),
        max_size: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--dataset" => a.datasets.push(it.next().expect("--dataset NAME")),
            "--preset" => a.preset = it.next().expect("--preset NAME"),
            "--max-size" => {
                a.max_size = Some(it.next().expect("--max-size N").parse().expect("number"))
            }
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

fn dataset_dir(name: &str) -> PathBuf {
    let p = PathBuf::from(name);
    if p.is_dir() {
        return p;
    }
    let base = std::env::var_os("COMVS_DATASETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared/datasets"));
    base.join(name)
}

struct DepthScore {
    evaluated: usize,
    valid: usize,
    within_1pct: usize,
    rel_errors: Vec<f32>,
}

fn main() {
    let args = parse_args();
    let gpu = Gpu::new().expect("GPU or lavapipe");
    println!(
        "adapter: {} ({:?})",
        gpu.adapter.name, gpu.adapter.device_type
    );
    for name in &args.datasets {
        let dir = dataset_dir(name);
        let meta: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("meta.json")).expect("meta.json"),
        )
        .expect("json");
        let depth_scale = meta["depth_scale"].as_f64().expect("depth_scale");
        let object = meta["kind"].as_str() == Some("object");
        let capture = Capture::open(&dir).unwrap_or_else(|e| panic!("{e}"));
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

        let mut score = DepthScore {
            evaluated: 0,
            valid: 0,
            within_1pct: 0,
            rel_errors: Vec::new(),
        };
        for (i, map) in result.maps.iter().enumerate() {
            let Some(map) = map else { continue };
            let stem = Path::new(&capture.images[i].name)
                .file_stem()
                .unwrap()
                .to_str()
                .unwrap()
                .to_owned();
            let gt = image::open(dir.join("gt/depth").join(format!("{stem}.png")))
                .expect("gt depth")
                .to_luma16();
            let mask = if object {
                image::open(dir.join("masks").join(&capture.images[i].name))
                    .ok()
                    .map(|m| m.to_luma8())
            } else {
                None
            };
            let f = gt.width() / map.width;
            assert!(
                f >= 1 && gt.width() == map.width * f,
                "ground truth {}x{} vs map {}x{}: use an integer downscale",
                gt.width(),
                gt.height(),
                map.width,
                map.height
            );
            for y in 0..map.height {
                for x in 0..map.width {
                    // Mean of the f×f ground-truth block (exact when f = 1).
                    let mut sum = 0.0;
                    let mut n = 0;
                    let mut in_mask = mask.is_none();
                    for dy in 0..f {
                        for dx in 0..f {
                            let v = gt.get_pixel(x * f + dx, y * f + dy).0[0];
                            if v > 0 {
                                sum += v as f64 / depth_scale;
                                n += 1;
                            }
                            if let Some(mk) = &mask {
                                in_mask |= mk.get_pixel(x * f + dx, y * f + dy).0[0] >= 128;
                            }
                        }
                    }
                    if n < f * f || !in_mask {
                        continue;
                    }
                    let truth = (sum / n as f64) as f32;
                    score.evaluated += 1;
                    let d = map.depth[(y * map.width + x) as usize];
                    if d > 0.0 {
                        score.valid += 1;
                        let e = (d - truth).abs() / truth;
                        score.rel_errors.push(e);
                        if e <= 0.01 {
                            score.within_1pct += 1;
                        }
                    }
                }
            }
        }
        score.rel_errors.sort_by(f32::total_cmp);
        let median = score
            .rel_errors
            .get(score.rel_errors.len() / 2)
            .copied()
            .unwrap_or(f32::NAN);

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
            "depth ({})  within 1 %: {:.1} % of valid pixels; median relative error {:.4} %; valid after filtering {:.1} % of {} evaluated pixels",
            if object {
                "masked pixels"
            } else {
                "all pixels"
            },
            100.0 * score.within_1pct as f64 / score.valid.max(1) as f64,
            100.0 * median,
            100.0 * score.valid as f64 / score.evaluated.max(1) as f64,
            score.evaluated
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
