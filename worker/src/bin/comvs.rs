//! `comvs`: the batch command line of CoMVS-GS. It parses arguments, runs the library and
//! prints; summaries, options and error classes live in the library. Exit status: 0 on
//! success, 2 for bad input (capture, options, input files), 1 for anything else.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use comvs_client::submit::{self, SubmitArgs};
use comvs_core::options::{OptionError, PipelineOptions, RefineOptions, Validate, overrides};
use comvs_core::scene::{Capture, DEFAULT_MAX_SIZE, ImageCheck};
use comvs_core::wire::InvalidCapture;
use comvs_worker::pipeline::{Event, Outputs, Pipeline, PipelineError};
use comvs_worker::refine::run::RefineError;
use serde_json::Value;
use tracing_subscriber::EnvFilter;

/// Exit status for bad input (as opposed to an internal failure).
const EXIT_INVALID_INPUT: u8 = 2;

#[derive(Parser)]
#[command(
    name = "comvs",
    version,
    about = "CoMVS-GS: posed images to accurate, compact surface meshes",
    long_about = "CoMVS-GS: posed images to accurate, compact surface meshes.\n\n\
        A capture is a directory with images/ (and optional masks/) plus a COLMAP model in \
        sparse/0/ (text or binary) or a nerfstudio transforms.json."
)]
struct Cli {
    /// More log output (-v info, -vv debug). RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a capture and print its summary: cameras, images, sparse points, scene bounds
    /// and each image's chosen source views. Exits with status 2 listing every problem found
    /// when the capture is invalid.
    Inspect {
        /// Capture directory.
        capture: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Longer image side after resizing, in pixels (the paper uses 1600).
        #[arg(long, default_value_t = DEFAULT_MAX_SIZE, value_parser = clap::value_parser!(u32).range(16..))]
        max_size: u32,
        /// Maximum number of source views per image.
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=64))]
        source_views: u32,
    },
    /// Multi-view stereo: PatchMatch depth + normal maps per view, filtering, and fusion into
    /// a point cloud with visibility. Writes DIR/depth/*.pfm, DIR/fused.ply (+ .vis, .conf),
    /// a COLMAP dense workspace in DIR/colmap/ and DIR/metrics.json.
    Mvs {
        /// Capture directory.
        capture: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        mvs: MvsArgs,
    },
    /// Surface mesh from fused points with visibility (ours or COLMAP's fused.ply +
    /// fused.ply.vis) by Delaunay graph cut, or from depth maps by TSDF. Writes DIR/mesh.glb,
    /// DIR/mesh.ply and DIR/metrics.json.
    Mesh {
        /// Capture directory (for the cameras).
        capture: PathBuf,
        /// Fused points; FUSED.ply.vis must sit next to it for the graph cut.
        #[arg(long)]
        points: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "graphcut", value_parser = ["graphcut", "tsdf"])]
        method: String,
        /// Depth maps for --method tsdf (default: the depth/ folder next to the points).
        #[arg(long)]
        depth: Option<PathBuf>,
        /// Resolution the points and depth maps were computed at.
        #[arg(long, default_value_t = DEFAULT_MAX_SIZE, value_parser = clap::value_parser!(u32).range(16..))]
        max_size: u32,
        /// TSDF voxel size in scene units (default: twice the median pixel footprint).
        #[arg(long)]
        voxel_size: Option<f64>,
        /// Override any meshing option, e.g. `--option clean.long_edge_factor=8` (the names
        /// are those of metrics.json's `options`).
        #[arg(long = "option", value_name = "KEY=VALUE")]
        options: Vec<String>,
    },
    /// Photometric refinement of a mesh with the capture's images (Vu et al. 2012): each
    /// vertex moves along the gradient of the multi-view ZNCC between every view and its
    /// best source views reprojected through the mesh, with a thin-plate regularity term,
    /// coarse to fine over --scales image scales, splitting and collapsing edges so faces
    /// follow the image resolution. Writes DIR/mesh.glb, DIR/mesh.ply and DIR/metrics.json
    /// (energy per step, vertices and faces before and after, time per scale).
    RefineMesh {
        /// Capture directory (cameras and images).
        capture: PathBuf,
        /// The mesh to refine, PLY or glb, in the capture's coordinates (e.g. a mesh.ply of
        /// `comvs mesh` or `comvs reconstruct`).
        #[arg(long)]
        mesh: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// Image scales, coarse to fine (default 2).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=8))]
        scales: Option<u32>,
        /// Longer image side of the finest scale, in pixels (default 1600).
        #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
        max_size: Option<u32>,
        /// Override any refinement option, e.g. `--option refine.regularity=0.1` (the names
        /// are those of metrics.json's `options`; the `refine.` prefix is optional).
        #[arg(long = "option", value_name = "KEY=VALUE")]
        options: Vec<String>,
    },
    /// The whole method: PatchMatch MVS → planar Gaussians trained with mutual supervision
    /// (PatchMatch rounds seeded by the renders feed L_pm) → the rendered depth checked across
    /// views and fused → Delaunay graph cut. Writes DIR/mesh.glb, DIR/mesh.ply,
    /// DIR/metrics.json, and DIR/mvs/, DIR/train/ (splats.ply, renders/), DIR/fuse/.
    /// `--mvs-only` runs PatchMatch → fusion → graph cut.
    Reconstruct {
        /// Capture directory.
        capture: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        mvs: MvsArgs,
        /// Initialisation of the Gaussians: `mvs` (fused MVS points) or `sfm` (the sparse
        /// points; no MVS stage).
        #[arg(long, default_value = "mvs", value_parser = ["mvs", "sfm"])]
        init: String,
        /// Train without PatchMatch rounds and L_pm (the ablation).
        #[arg(long)]
        no_patchmatch: bool,
        /// `graphcut` (default) or `tsdf` (TSDF fusion of the depth maps).
        #[arg(long, default_value = "graphcut", value_parser = ["graphcut", "tsdf"])]
        mesh_method: String,
        /// The MVS-only pipeline (no Gaussians).
        #[arg(long, conflicts_with_all = ["no_patchmatch", "init"])]
        mvs_only: bool,
        /// Training iterations (overrides the preset).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        iterations: Option<u32>,
    },
    /// Train planar Gaussians on a capture: initialised from fused MVS points (running MVS
    /// first unless --points is given) or, with --init sfm, from the sparse points. Writes
    /// DIR/splats.ply (3DGS PLY), DIR/metrics.json, DIR/renders/ (the held-out views: every
    /// 8th image) and checkpoints in DIR/checkpoint/ that --resume continues from.
    Train {
        /// Capture directory.
        capture: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// Initialisation: `mvs` (planar Gaussians on fused MVS points) or `sfm` (the sparse
        /// COLMAP points, isotropic, as 3DGS).
        #[arg(long, default_value = "mvs", value_parser = ["mvs", "sfm"])]
        init: String,
        /// Fused points with normals for --init mvs (default: run MVS into DIR/mvs/).
        #[arg(long)]
        points: Option<PathBuf>,
        /// Parameter preset: `paper` (30,000 iterations at 1600 px), `fast` (3,000 at ≤ 320)
        /// or `quick` (300 at ≤ 128).
        #[arg(long, default_value = "paper", value_parser = ["paper", "fast", "quick"])]
        preset: String,
        /// Training iterations (overrides the preset).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        iterations: Option<u32>,
        /// Longer image side in pixels for MVS and training (training stays at ≤ 320 in the
        /// fast preset).
        #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
        max_size: Option<u32>,
        /// Continue from the checkpoint in this earlier output directory.
        #[arg(long)]
        resume: Option<PathBuf>,
        /// Override any option, e.g. `--option train.loss.flatten=50` (names as in
        /// metrics.json's `options`; bare names are PatchMatch options).
        #[arg(long = "option", value_name = "KEY=VALUE")]
        options: Vec<String>,
    },
    /// Show the GPU adapter the pipeline would use (a real GPU, else lavapipe on the CPU).
    Gpu,
    /// Upload a capture to a comvs-server as a new job (resuming an interrupted upload of the
    /// same capture and options), commit it, and with --wait follow it to the end and
    /// download its outputs. Exit status 0 only if the job succeeded (without --wait: if it
    /// was queued).
    Submit(SubmitArgs),
    /// Fit random Gaussians to one image with Adam (a check of the differentiable
    /// rasterizer). Writes DIR/render.png, DIR/splats.ply (3DGS layout), DIR/metrics.json and
    /// prints the final PSNR as its last line (`psnr=27.31`).
    FitImage {
        /// An 8-bit PNG or JPEG.
        image: PathBuf,
        /// Adam iterations.
        #[arg(long, default_value_t = 300)]
        iters: u32,
        /// Number of Gaussians.
        #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u32).range(1..))]
        splats: u32,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        /// Shrink the image so its longer side is at most this many pixels.
        #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
        max_size: Option<u32>,
        /// SH degree of the colours (0–3).
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=3))]
        sh_degree: u32,
        /// Seed of the random initial splats.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// The pipeline settings shared by `mvs` and `reconstruct`.
#[derive(clap::Args)]
struct MvsArgs {
    /// Parameter preset: `paper` (the paper's settings), `fast` (smaller, fewer iterations)
    /// or `quick` (fast MVS, 300 training iterations at ≤ 128 px: minutes on a CPU).
    #[arg(long, default_value = "paper", value_parser = ["paper", "fast", "quick"])]
    preset: String,
    /// Longer image side in pixels (overrides the preset: paper 1600, fast 640).
    #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
    max_size: Option<u32>,
    /// Override any option, e.g. `--option iterations=6 --option filter.max_cost=0.8` (bare
    /// names are PatchMatch options, `mesh.NAME` meshing options; the names are those of
    /// metrics.json's `options`).
    #[arg(long = "option", value_name = "KEY=VALUE")]
    options: Vec<String>,
}

impl MvsArgs {
    /// The job-option pairs these arguments stand for.
    fn pairs(&self) -> Result<Vec<(String, Value)>, OptionError> {
        let mut pairs = vec![("preset".to_owned(), Value::from(self.preset.clone()))];
        if let Some(m) = self.max_size {
            pairs.push(("max_size".into(), m.into()));
        }
        pairs.extend(overrides::parse_all(&self.options)?);
        Ok(pairs)
    }
}

fn main() -> ExitCode {
    // SAFETY: first thing in main; no other thread exists yet.
    unsafe { comvs_worker::gpu::device::quiet_headless_vulkan() };
    let cli = Cli::parse();
    let default_level = ["warn", "info", "debug"][cli.verbose.min(2) as usize];
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_level)),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Inspect {
            capture,
            json,
            max_size,
            source_views,
        } => return inspect(&capture, json, max_size, source_views as usize),
        Command::Mvs { capture, out, mvs } => mvs_command(&capture, &out, &mvs),
        Command::Mesh {
            capture,
            points,
            out,
            method,
            depth,
            max_size,
            voxel_size,
            options,
        } => mesh_command(MeshArgs {
            capture,
            points,
            out,
            method,
            depth,
            max_size,
            voxel_size,
            options,
        }),
        Command::RefineMesh {
            capture,
            mesh,
            out,
            scales,
            max_size,
            options,
        } => refine_mesh_command(&capture, &mesh, &out, scales, max_size, &options),
        Command::Reconstruct {
            capture,
            out,
            mvs,
            init,
            no_patchmatch,
            mesh_method,
            mvs_only,
            iterations,
        } => {
            let mut pairs = vec![
                ("init".to_owned(), Value::from(init)),
                ("mesh.method".to_owned(), Value::from(mesh_method)),
                (
                    "method".to_owned(),
                    Value::from(if mvs_only { "mvs-only" } else { "full" }),
                ),
            ];
            if no_patchmatch {
                pairs.push(("patchmatch".into(), Value::from(false)));
            }
            if let Some(n) = iterations {
                pairs.push(("train.iterations".into(), n.into()));
            }
            reconstruct(&capture, &out, &mvs, pairs)
        }
        Command::Train {
            capture,
            out,
            init,
            points,
            preset,
            iterations,
            max_size,
            resume,
            options,
        } => train_command(TrainArgs {
            capture,
            out,
            init,
            points,
            preset,
            iterations,
            max_size,
            resume,
            options,
        }),
        Command::Gpu => return gpu(),
        Command::Submit(args) => return submit::run(&args),
        Command::FitImage {
            image,
            iters,
            splats,
            out,
            max_size,
            sh_degree,
            seed,
        } => return fit_image(&image, iters, splats, &out, max_size, sh_degree, seed),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Why a command failed, and so its exit status.
enum Failure {
    Capture(PathBuf, comvs_core::scene::CaptureErrors),
    Options(OptionError),
    Pipeline(PipelineError),
    Refine(RefineError),
}

impl Failure {
    fn exit_code(&self) -> u8 {
        match self {
            Failure::Capture(..) | Failure::Options(_) => EXIT_INVALID_INPUT,
            Failure::Pipeline(e) => e.exit_code(),
            Failure::Refine(e) if e.is_bad_input() => EXIT_INVALID_INPUT,
            Failure::Refine(_) => 1,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Capture(root, e) => write!(f, "{}: {e}", root.display()),
            Failure::Options(e) => write!(f, "{e}"),
            Failure::Pipeline(e) => write!(f, "{e}"),
            Failure::Refine(e) => write!(f, "{e}"),
        }
    }
}

impl From<OptionError> for Failure {
    fn from(e: OptionError) -> Self {
        Failure::Options(e)
    }
}

impl From<PipelineError> for Failure {
    fn from(e: PipelineError) -> Self {
        Failure::Pipeline(e)
    }
}

fn open_capture(root: &Path, check: ImageCheck) -> Result<Capture, Failure> {
    Capture::open_with(root, check).map_err(|e| Failure::Capture(root.to_path_buf(), e))
}

/// Progress on stderr: a bar on a terminal. Where stderr is not one (a log file, CI, `nohup`)
/// the bar draws nothing, so a plain line is printed instead on each change of stage and at
/// most every [`PLAIN_PROGRESS_EVERY`] within one: a redirected run still shows where it is.
struct Progress {
    bar: indicatif::ProgressBar,
    plain: Option<PlainProgress>,
}

struct PlainProgress {
    start: std::time::Instant,
    /// The stage and time of the last line printed.
    last: Option<(String, std::time::Instant)>,
}

const PLAIN_PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_secs(30);

impl Progress {
    /// `template` is indicatif's; `{prefix}` shows the stage.
    fn new(template: &str) -> Self {
        use std::io::IsTerminal;
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(template)
                .expect("template")
                .progress_chars("=> "),
        );
        let plain = (!std::io::stderr().is_terminal()).then(|| PlainProgress {
            start: std::time::Instant::now(),
            last: None,
        });
        Self { bar, plain }
    }

    fn update(&mut self, stage: &str, fraction: f64, message: String) {
        if let Some(p) = &mut self.plain {
            let now = std::time::Instant::now();
            let due = match &p.last {
                None => true,
                Some((last, at)) => last != stage || now - *at >= PLAIN_PROGRESS_EVERY,
            };
            if due {
                eprintln!(
                    "[{:>6.0} s] {stage} {:>3.0} %  {message}",
                    (now - p.start).as_secs_f64(),
                    fraction * 100.0
                );
                p.last = Some((stage.to_owned(), now));
            }
        }
        self.bar.set_prefix(stage.to_owned());
        self.bar.set_message(message);
        self.bar.set_position((fraction * 1000.0) as u64);
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// Runs `pipeline` with progress on stderr ([`Progress`]).
fn run_with_progress(
    pipeline: &Pipeline,
    capture: &Capture,
    work: &Path,
) -> Result<Outputs, PipelineError> {
    let mut progress =
        Progress::new("{prefix:>5} [{bar:40}] {percent:>3}%  {msg}  {elapsed_precise} (eta {eta})");
    let mut on_event = |e: Event| {
        if let Event::Progress {
            stage,
            fraction,
            message,
        } = e
        {
            progress.update(stage.name(), fraction, message);
        }
    };
    let result = pipeline.run(capture, work, None, &mut on_event);
    progress.finish();
    result
}

fn mvs_command(root: &Path, out: &Path, args: &MvsArgs) -> Result<(), Failure> {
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

struct MeshArgs {
    capture: PathBuf,
    points: PathBuf,
    out: PathBuf,
    method: String,
    depth: Option<PathBuf>,
    max_size: u32,
    voxel_size: Option<f64>,
    options: Vec<String>,
}

fn mesh_command(a: MeshArgs) -> Result<(), Failure> {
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

fn refine_mesh_command(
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

fn reconstruct(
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

struct TrainArgs {
    capture: PathBuf,
    out: PathBuf,
    init: String,
    points: Option<PathBuf>,
    preset: String,
    iterations: Option<u32>,
    max_size: Option<u32>,
    resume: Option<PathBuf>,
    options: Vec<String>,
}

/// `p` against the working directory (stages resolve relative paths against their DIR).
fn absolute(p: PathBuf) -> PathBuf {
    std::path::absolute(&p).unwrap_or(p)
}

fn train_command(a: TrainArgs) -> Result<(), Failure> {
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

fn inspect(root: &Path, json: bool, max_size: u32, source_views: usize) -> ExitCode {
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
fn fit_image(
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

fn gpu() -> ExitCode {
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
