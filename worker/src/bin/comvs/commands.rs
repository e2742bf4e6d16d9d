//! One function per subcommand: open the inputs, run the library, print what it made.

use crate::MvsArgs;
use crate::failure::{EXIT_INVALID_INPUT, Failure, open_capture};
use crate::progress::{Progress, run_with_progress};
use comvs_core::options::{OptionError, PipelineOptions, RefineOptions, Validate, overrides};
use comvs_core::scene::{Capture, DEFAULT_MAX_SIZE, ImageCheck};
use comvs_core::wire::InvalidCapture;
use comvs_worker::pipeline::Pipeline;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

pub(crate) fn mvs_command(root: &Path, out: &Path, args: &MvsArgs) -> Result<(), Failure> {
    let capture = open_capture(root, ImageCheck::Decode)?;
    let pairs = args.pairs()?;
    if let Some((key, _)) = pairs.iter().find(|(k, _)| k.starts_with("mesh.")) {
        return Err(
            OptionError::new(key, "comvs mvs does not mesh (use comvs reconstruct)").into(),
        );
    }
    let opts = PipelineOptions::from_pairs(&pairs)?;
    let outputs = run_with_progress(&Pipeline::mvs(opts.mvs), &capture, out)?;
    if let Some(m) = &outputs.metrics.mvs {
        println!("{}", m.summary());
    }
    println!("wrote {}", out.join("fused.ply").display());
    Ok(())
}

#[derive(clap::Args)]
pub(crate) struct MeshArgs {
    /// Capture directory (for the cameras).
    pub(crate) capture: PathBuf,
    /// Fused points; FUSED.ply.vis must sit next to it for the graph cut.
    #[arg(long)]
    pub(crate) points: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long, default_value = "graphcut", value_parser = ["graphcut", "tsdf"])]
    pub(crate) method: String,
    /// Depth maps for --method tsdf (default: the depth/ folder next to the points).
    #[arg(long)]
    pub(crate) depth: Option<PathBuf>,
    /// Resolution the points and depth maps were computed at.
    #[arg(long, default_value_t = DEFAULT_MAX_SIZE, value_parser = clap::value_parser!(u32).range(16..))]
    pub(crate) max_size: u32,
    /// TSDF voxel size in scene units (default: twice the median pixel footprint).
    #[arg(long)]
    pub(crate) voxel_size: Option<f64>,
    /// Override any meshing option, e.g. `--option clean.long_edge_factor=8` (the names
    /// are those of metrics.json's `options`).
    #[arg(long = "option", value_name = "KEY=VALUE")]
    pub(crate) options: Vec<String>,
}

pub(crate) fn mesh_command(a: MeshArgs) -> Result<(), Failure> {
    // The graph cut uses only the cameras: image headers suffice; TSDF colours need pixels.
    let check = if a.method == "tsdf" {
        ImageCheck::Decode
    } else {
        ImageCheck::Header
    };
    let capture = open_capture(&a.capture, check)?;
    let mut pairs = vec![
        ("mesh.method".to_owned(), Value::from(a.method.clone())),
        ("max_size".to_owned(), Value::from(a.max_size)),
    ];
    if let Some(v) = a.voxel_size {
        pairs.push(("mesh.tsdf.voxel_size".into(), v.into()));
    }
    // `--option clean.long_edge_factor=8` (or `mesh.clean…`): meshing options.
    for (key, value) in overrides::parse_all(&a.options)? {
        let key = if key.starts_with("mesh.") {
            key
        } else {
            format!("mesh.{key}")
        };
        pairs.push((key, value));
    }
    let opts = PipelineOptions::from_pairs(&pairs)?;
    // The pipeline resolves stage paths inside the output directory; the user's paths are
    // relative to where they ran the command.
    let pipeline = Pipeline::mesh(opts.mesh, absolute(a.points), a.depth.map(absolute));
    let outputs = run_with_progress(&pipeline, &capture, &a.out)?;
    if let Some(m) = &outputs.metrics.mesh {
        println!("{}", m.summary());
    }
    println!("wrote {}", a.out.join("mesh.glb").display());
    Ok(())
}

pub(crate) fn refine_mesh_command(
    root: &Path,
    mesh: &Path,
    out: &Path,
    scales: Option<u32>,
    max_size: Option<u32>,
    options: &[String],
) -> Result<(), Failure> {
    let capture = open_capture(root, ImageCheck::Decode)?;
    let mut pairs = Vec::new();
    if let Some(s) = scales {
        pairs.push(("scales".to_owned(), Value::from(s)));
    }
    if let Some(m) = max_size {
        pairs.push(("max_size".to_owned(), Value::from(m)));
    }
    for (key, value) in overrides::parse_all(options)? {
        let key = key
            .strip_prefix("refine.")
            .map(str::to_owned)
            .unwrap_or(key);
        pairs.push((key, value));
    }
    let opts = overrides::apply(&RefineOptions::default(), &pairs)
        .map_err(|e| OptionError::new(format!("refine.{}", e.key), e.message))?;
    opts.validate().map_err(|e| e.within("refine"))?;
    let mut bar =
        Progress::new("{prefix} [{bar:40}] {percent:>3}%  {msg}  {elapsed_precise} (eta {eta})");
    let mut progress = |fraction: f64, message: String| bar.update("refine", fraction, message);
    let gpu = comvs_worker::gpu::Gpu::shared().ok();
    let gpu = comvs_worker::refine::run::lookup_gpu(gpu);
    let result =
        comvs_worker::refine::run::refine_files(&capture, mesh, out, &opts, gpu, &mut progress);
    bar.finish();
    let (_, metrics) = result.map_err(Failure::Refine)?;
    println!("{}", metrics.summary());
    println!("wrote {}", out.join("mesh.glb").display());
    Ok(())
}

pub(crate) fn reconstruct(
    root: &Path,
    out: &Path,
    args: &MvsArgs,
    flags: Vec<(String, Value)>,
) -> Result<(), Failure> {
    let capture = open_capture(root, ImageCheck::Decode)?;
    // The flags first: an explicit --option of the same key wins.
    let mut pairs = args.pairs()?;
    pairs.splice(1..1, flags);
    let opts = PipelineOptions::from_pairs(&pairs)?;
    let outputs = run_with_progress(&Pipeline::reconstruct(&opts), &capture, out)?;
    let m = &outputs.metrics;
    if let Some(mvs) = &m.mvs {
        println!("{}", mvs.summary());
        println!("wrote {}", out.join("mvs/fused.ply").display());
    }
    if let Some(t) = &m.train {
        println!("{}", t.summary());
        println!("wrote {}", out.join("train/splats.ply").display());
    }
    if let Some(f) = &m.fuse {
        println!(
            "rendered depth of {} views at {}x{}: {:.1}% of pixels kept{}, {} points fused{}",
            f.views,
            f.width,
            f.height,
            100.0 * f.pixels_kept as f64 / f.pixels_total.max(1) as f64,
            if f.pixels_left_to_mvs > 0 {
                format!(
                    " ({:.1}% where MVS has depth, left to its points)",
                    100.0 * f.pixels_left_to_mvs as f64 / f.pixels_total.max(1) as f64
                )
            } else {
                String::new()
            },
            f.points_fused - f.points_from_mvs,
            if f.points_from_mvs > 0 {
                format!(
                    ", with the {} MVS points {}",
                    f.points_from_mvs, f.points_fused
                )
            } else {
                String::new()
            }
        );
        println!("wrote {}", out.join("fuse/fused.ply").display());
    }
    if let Some(mesh) = &m.mesh {
        println!("{}", mesh.summary());
    }
    if let Some(r) = &m.refine {
        println!("{}", r.summary());
    }
    println!("wrote {}", out.join("mesh.glb").display());
    Ok(())
}

#[derive(clap::Args)]
pub(crate) struct TrainArgs {
    /// Capture directory.
    pub(crate) capture: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Initialisation: `mvs` (planar Gaussians on fused MVS points) or `sfm` (the sparse
    /// COLMAP points, isotropic, as 3DGS).
    #[arg(long, default_value = "mvs", value_parser = ["mvs", "sfm"])]
    pub(crate) init: String,
    /// Fused points with normals for --init mvs (default: run MVS into DIR/mvs/).
    #[arg(long)]
    pub(crate) points: Option<PathBuf>,
    /// Parameter preset: `paper` (30,000 iterations at 1600 px), `fast` (3,000 at ≤ 320)
    /// or `quick` (300 at ≤ 128).
    #[arg(long, default_value = "paper", value_parser = ["paper", "fast", "quick"])]
    pub(crate) preset: String,
    /// Training iterations (overrides the preset).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub(crate) iterations: Option<u32>,
    /// Longer image side in pixels for MVS and training (training stays at ≤ 320 in the
    /// fast preset).
    #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
    pub(crate) max_size: Option<u32>,
    /// Continue from the checkpoint in this earlier output directory.
    #[arg(long)]
    pub(crate) resume: Option<PathBuf>,
    /// Override any option, e.g. `--option train.loss.flatten=50` (names as in
    /// metrics.json's `options`; bare names are PatchMatch options).
    #[arg(long = "option", value_name = "KEY=VALUE")]
    pub(crate) options: Vec<String>,
}

/// `p` against the working directory (stages resolve relative paths against their DIR).
fn absolute(p: PathBuf) -> PathBuf {
    std::path::absolute(&p).unwrap_or(p)
}

pub(crate) fn train_command(a: TrainArgs) -> Result<(), Failure> {
    let capture = open_capture(&a.capture, ImageCheck::Decode)?;
    let mut pairs = vec![
        ("preset".to_owned(), Value::from(a.preset.clone())),
        ("train.init".to_owned(), Value::from(a.init.clone())),
    ];
    if let Some(m) = a.max_size {
        pairs.push(("max_size".into(), m.into()));
    }
    if let Some(n) = a.iterations {
        pairs.push(("train.iterations".into(), n.into()));
    }
    pairs.extend(overrides::parse_all(&a.options)?);
    let opts = PipelineOptions::from_pairs(&pairs)?;
    // The pipeline resolves relative paths against DIR; the user meant the working directory.
    let pipeline = Pipeline::train(&opts, a.points.map(absolute), a.resume.map(absolute));
    let outputs = run_with_progress(&pipeline, &capture, &a.out)?;
    if let Some(m) = &outputs.metrics.mvs {
        println!("{}", m.summary());
    }
    if let Some(t) = &outputs.metrics.train {
        println!("{}", t.summary());
    }
    println!("wrote {}", a.out.join("splats.ply").display());
    Ok(())
}

pub(crate) fn inspect(root: &Path, json: bool, max_size: u32, source_views: usize) -> ExitCode {
    let capture = match Capture::open(root) {
        Ok(c) => c,
        Err(errors) => {
            if json {
                let report = InvalidCapture {
                    root: root.display().to_string(),
                    problems: errors.reports(),
                };
                print_out(&(serde_json::to_string_pretty(&report).expect("json") + "\n"));
            } else {
                eprintln!("error: {}: {errors}", root.display());
            }
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    let root_text = root.display().to_string();
    let summary = match comvs_worker::inspect::capture_summary(
        &root_text,
        &capture,
        max_size,
        source_views,
    ) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    let text = if json {
        serde_json::to_string_pretty(&summary).expect("json") + "\n"
    } else {
        comvs_worker::inspect::summary_text(&summary, &capture)
    };
    print_out(&text);
    ExitCode::SUCCESS
}

/// Writes to stdout, treating a closed pipe (`comvs inspect … | head`) as success.
fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

/// `comvs fit-image`: the rasterizer's forward and backward passes end to end.
pub(crate) fn fit_image(
    image: &Path,
    iters: u32,
    splats: u32,
    out: &Path,
    max_size: Option<u32>,
    sh_degree: u32,
    seed: u64,
) -> ExitCode {
    use comvs_worker::splat::{Rasterizer, fit};
    let run = || -> Result<f64, String> {
        let (target, w, h) = fit::load_image(image, max_size)?;
        let options = fit::FitOptions {
            iterations: iters,
            splats: splats as usize,
            sh_degree,
            seed,
            ..Default::default()
        };
        options.validate()?;
        let gpu = comvs_worker::gpu::Gpu::new().map_err(|e| e.to_string())?;
        let rasterizer = Rasterizer::new(&gpu).map_err(|e| e.to_string())?;
        let result = fit::fit_image(&gpu, &rasterizer, &target, (w, h), &options)
            .map_err(|e| e.to_string())?;
        fit::write_outputs(out, &result, &options)?;
        println!(
            "{w}x{h}, {splats} splats, {iters} iterations in {:.1} s: PSNR {:.2} -> {:.2} dB; wrote {}",
            result.seconds,
            result.psnr_curve[0],
            result.psnr,
            out.display()
        );
        Ok(result.psnr)
    };
    match run() {
        Ok(psnr) => {
            println!("psnr={psnr:.2}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

pub(crate) fn gpu() -> ExitCode {
    match comvs_worker::gpu::Gpu::new() {
        Ok(g) => {
            print_out(&g.describe());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
