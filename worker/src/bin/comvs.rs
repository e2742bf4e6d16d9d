//! `comvs`: the batch command line of CoMVS-GS.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use comvs_worker::mvs::patchmatch::PatchMatchOptions;
use comvs_worker::mvs::view_selection::{ViewSelectionOptions, select_source_views};
use comvs_worker::scene::{Capture, DEFAULT_MAX_SIZE, ImageCheck};
use comvs_worker::wire::{CaptureSummary, InvalidCapture, ViewSummary};
use tracing_subscriber::EnvFilter;

/// Exit status for an invalid capture (bad input, as opposed to an internal failure).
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
    /// The MVS-only pipeline: PatchMatch → fusion → graph cut. Writes DIR/mesh.glb,
    /// DIR/metrics.json and the MVS outputs in DIR/mvs/.
    Reconstruct {
        /// Capture directory.
        capture: PathBuf,
        /// Output directory (created).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        mvs: MvsArgs,
    },
    /// Show the GPU adapter the pipeline would use (a real GPU, else lavapipe on the CPU).
    Gpu,
    /// Upload a capture to a comvs-server as a new job (resuming an interrupted upload of the
    /// same capture and options), commit it, and with --wait follow it to the end and
    /// download its outputs. Exit status 0 only if the job succeeded (without --wait: if it
    /// was queued).
    Submit {
        /// Capture directory.
        capture: PathBuf,
        /// Server URL, e.g. http://127.0.0.1:8080.
        #[arg(long, env = "COMVS_SERVER")]
        server: String,
        /// Client-scope token.
        #[arg(long, env = "COMVS_TOKEN", hide_env_values = true)]
        token: String,
        /// Pipeline option, e.g. `--option preset=fast --option max_size=384`.
        #[arg(long = "option", value_name = "KEY=VALUE")]
        options: Vec<String>,
        /// Job name shown in listings (default: the capture folder's name).
        #[arg(long)]
        name: Option<String>,
        /// Follow the job's progress until it ends.
        #[arg(long)]
        wait: bool,
        /// With --wait: download the outputs (mesh.glb, metrics.json, …) into DIR.
        #[arg(long, requires = "wait")]
        out: Option<PathBuf>,
    },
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

/// The MVS settings shared by `mvs` and `reconstruct`.
#[derive(clap::Args)]
struct MvsArgs {
    /// Parameter preset: `paper` (the paper's settings) or `fast` (smaller, fewer iterations).
    #[arg(long, default_value = "paper", value_parser = ["paper", "fast"])]
    preset: String,
    /// Longer image side in pixels (overrides the preset: paper 1600, fast 640).
    #[arg(long, value_parser = clap::value_parser!(u32).range(16..))]
    max_size: Option<u32>,
    /// Override any PatchMatch option, e.g. `--option iterations=6 --option
    /// filter.max_cost=0.8` (the names are those of metrics.json's `options`).
    #[arg(long = "option", value_name = "KEY=VALUE")]
    options: Vec<String>,
}

impl MvsArgs {
    fn options(&self) -> Result<PatchMatchOptions, String> {
        let mut opts = PatchMatchOptions::preset(&self.preset).expect("clap checked the preset");
        if let Some(m) = self.max_size {
            opts.max_size = m;
        }
        opts.with_overrides(&self.options)
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let default_level = ["warn", "info", "debug"][cli.verbose.min(2) as usize];
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_level)),
        )
        .with_writer(std::io::stderr)
        .init();
    match cli.command {
        Command::Inspect {
            capture,
            json,
            max_size,
            source_views,
        } => inspect(capture, json, max_size, source_views as usize),
        Command::Mvs {
            capture,
            out,
            mvs: args,
        } => mvs(capture, out, &args),
        Command::Mesh {
            capture,
            points,
            out,
            method,
            depth,
            max_size,
            voxel_size,
            options,
        } => mesh(
            capture, points, out, &method, depth, max_size, voxel_size, &options,
        ),
        Command::Reconstruct {
            capture,
            out,
            mvs: args,
        } => reconstruct(capture, out, &args),
        Command::Gpu => gpu(),
        Command::Submit {
            capture,
            server,
            token,
            options,
            name,
            wait,
            out,
        } => comvs_worker::submit::run(
            &capture,
            &server,
            &token,
            &options,
            name,
            wait,
            out.as_deref(),
        ),
        Command::FitImage {
            image,
            iters,
            splats,
            out,
            max_size,
            sh_degree,
            seed,
        } => fit_image(&image, iters, splats, &out, max_size, sh_degree, seed),
    }
}

/// `comvs fit-image`: the rasterizer's forward and backward passes end to end.
fn fit_image(
    image: &std::path::Path,
    iters: u32,
    splats: u32,
    out: &std::path::Path,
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

fn mesh_options(
    method: &str,
    max_size: u32,
    voxel_size: Option<f64>,
) -> comvs_worker::mesh::run::MeshOptions {
    use comvs_worker::mesh::run::{MeshMethod, MeshOptions};
    let mut opts = MeshOptions {
        method: if method == "tsdf" {
            MeshMethod::Tsdf
        } else {
            MeshMethod::Graphcut
        },
        max_size,
        ..Default::default()
    };
    if let Some(v) = voxel_size {
        opts.tsdf.voxel_size = v;
    }
    opts
}

fn print_mesh(m: &comvs_worker::mesh::run::MeshMetrics, out: &std::path::Path) {
    let memory = m.peak_memory_bytes / (1 << 20);
    match &m.tsdf {
        // The TSDF integrates depth maps: there are no points, merges or tetrahedra to report.
        Some(t) => println!(
            "TSDF at voxel {:.*} ({} voxels) -> {} faces, {} vertices in {:.1} s (peak memory {} MB)",
            // Three significant digits, whatever the scene's scale.
            (2.0 - t.voxel_size.log10().floor()).clamp(0.0, 17.0) as usize,
            t.voxel_size,
            t.voxels,
            m.faces,
            m.vertices,
            m.timings.total_s,
            memory
        ),
        None => println!(
            "{} points -> {} after merging, {} tetrahedra, {} faces, {} vertices in {:.1} s (peak memory {} MB)",
            m.points_in,
            m.vertices_after_merge,
            m.tetrahedra,
            m.faces,
            m.vertices,
            m.timings.total_s,
            memory
        ),
    }
    println!("wrote {}", out.join("mesh.glb").display());
}

#[allow(clippy::too_many_arguments)]
fn mesh(
    root: PathBuf,
    points: PathBuf,
    out: PathBuf,
    method: &str,
    depth: Option<PathBuf>,
    max_size: u32,
    voxel_size: Option<f64>,
    overrides: &[String],
) -> ExitCode {
    // The graph cut uses only the cameras: image headers suffice; TSDF colours need pixels.
    let check = if method == "tsdf" {
        ImageCheck::Decode
    } else {
        ImageCheck::Header
    };
    let Some(capture) = open_capture_with(&root, check) else {
        return ExitCode::from(EXIT_INVALID_INPUT);
    };
    let opts = match comvs_worker::overrides::apply(
        &mesh_options(method, max_size, voxel_size),
        overrides,
    ) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    match comvs_worker::mesh::run::run(&capture, &points, depth.as_deref(), &opts, &out) {
        Ok((_, m)) => {
            print_mesh(&m, &out);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_INVALID_INPUT)
        }
    }
}

fn reconstruct(root: PathBuf, out: PathBuf, args: &MvsArgs) -> ExitCode {
    use comvs_worker::pipeline::{self, Event, PipelineOptions};
    let Some(capture) = open_capture(&root) else {
        return ExitCode::from(EXIT_INVALID_INPUT);
    };
    let mut pairs = vec![(
        "preset".to_owned(),
        serde_json::Value::from(args.preset.clone()),
    )];
    if let Some(m) = args.max_size {
        pairs.push(("max_size".into(), m.into()));
    }
    for o in &args.options {
        match comvs_worker::overrides::parse(o) {
            Ok(pair) => pairs.push(pair),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_INVALID_INPUT);
            }
        }
    }
    let opts = match PipelineOptions::from_pairs(&pairs) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>5} [{bar:40}] {percent:>3}%  {msg}  {elapsed_precise} (eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let mut on_event = |e: Event| {
        if let Event::Progress {
            stage,
            fraction,
            message,
        } = e
        {
            bar.set_prefix(stage.name());
            bar.set_message(message);
            bar.set_position((fraction * 1000.0) as u64);
        }
    };
    let result = pipeline::run(&capture, &out, &opts, None, &mut on_event);
    bar.finish_and_clear();
    match result {
        Ok(o) => {
            let mvs = &o.metrics["mvs"];
            let f = |v: &serde_json::Value| v.as_f64().unwrap_or(0.0);
            println!(
                "{} views ({} skipped) in {:.1} s ({:.2} s per view on {}), {:.1}% of pixels kept, {} points fused",
                mvs["views"],
                mvs["views_skipped"].as_array().map_or(0, Vec::len),
                f(&mvs["timings"]["total_s"]),
                f(&mvs["timings"]["per_view_s"]),
                mvs["adapter"].as_str().unwrap_or("?"),
                100.0 * f(&mvs["pixels_kept_fraction"]),
                mvs["points_fused"]
            );
            println!("wrote {}", out.join("mvs/fused.ply").display());
            print_mesh(&o.mesh, &out);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            if e.retryable() {
                ExitCode::FAILURE
            } else {
                ExitCode::from(EXIT_INVALID_INPUT)
            }
        }
    }
}

fn open_capture(root: &std::path::Path) -> Option<Capture> {
    open_capture_with(root, ImageCheck::Decode)
}

fn open_capture_with(root: &std::path::Path, check: ImageCheck) -> Option<Capture> {
    match Capture::open_with(root, check) {
        Ok(c) => Some(c),
        Err(errors) => {
            eprintln!("error: {}: {errors}", root.display());
            None
        }
    }
}

fn mvs(root: PathBuf, out: PathBuf, args: &MvsArgs) -> ExitCode {
    let Some(capture) = open_capture(&root) else {
        return ExitCode::from(EXIT_INVALID_INPUT);
    };
    let opts = match args.options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    match run_mvs(&capture, &out, &opts) {
        Ok(()) => ExitCode::SUCCESS,
        Err(code) => code,
    }
}

/// The MVS stage with a progress bar; prints the summary line.
fn run_mvs(
    capture: &Capture,
    out: &std::path::Path,
    opts: &PatchMatchOptions,
) -> Result<(), ExitCode> {
    use comvs_worker::mvs::patchmatch::MvsStage;
    let gpu = match comvs_worker::gpu::Gpu::new() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e}");
            return Err(ExitCode::FAILURE);
        }
    };
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>12} [{bar:40}] {pos}/{len} views  {elapsed_precise} (eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    let mut progress = |stage: MvsStage, done: usize, total: usize| {
        let name = match stage {
            MvsStage::Load => "loading",
            MvsStage::Photometric => "patchmatch",
            MvsStage::Geometric => "geometric",
            MvsStage::Refine => "refining",
            MvsStage::Fusion => "fusing",
        };
        if bar.message() != name {
            bar.reset();
            bar.set_message(name);
        }
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let result = comvs_worker::mvs::run::run(&gpu, capture, opts, out, &mut progress);
    bar.finish_and_clear();
    match result {
        Ok(r) => {
            let m = &r.metrics;
            println!(
                "{} views ({} skipped) in {:.1} s ({:.2} s per view on {}), {:.1}% of pixels kept, {} points fused",
                m.views,
                m.views_skipped.len(),
                m.timings.total_s,
                m.timings.per_view_s,
                m.adapter,
                100.0 * m.pixels_kept_fraction,
                m.points_fused
            );
            println!("wrote {}", out.join("fused.ply").display());
            Ok(())
        }
        Err(e) => {
            eprintln!("error: {e}");
            Err(ExitCode::FAILURE)
        }
    }
}

fn inspect(root: PathBuf, json: bool, max_size: u32, source_views: usize) -> ExitCode {
    let capture = match Capture::open(&root) {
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
    let views = capture.views(max_size);
    let opts = ViewSelectionOptions {
        max_source_views: source_views,
        ..Default::default()
    };
    let selection = select_source_views(&capture, &views, &opts);
    let summary = CaptureSummary {
        root: root.display().to_string(),
        format: capture.format,
        cameras: capture.cameras.len(),
        images: capture.images.len(),
        points3d: capture.points.len(),
        mean_track_length: capture.mean_track_length(),
        max_size,
        scene_bounds: capture.scene_bounds(),
        view_selection: selection.method.name().into(),
        views: capture
            .images
            .iter()
            .zip(&views)
            .zip(&selection.sources)
            .map(|((im, g), src)| ViewSummary {
                id: im.id,
                name: im.name.clone(),
                size: [g.width, g.height],
                source_views: src
                    .iter()
                    .map(|s| capture.images[s.index].name.clone())
                    .collect(),
                source_scores: src
                    .iter()
                    .map(|s| (s.score * 1000.0).round() / 1000.0)
                    .collect(),
            })
            .collect(),
    };
    let text = if json {
        serde_json::to_string_pretty(&summary).expect("json") + "\n"
    } else {
        summary_text(&summary, &capture)
    };
    print_out(&text);
    ExitCode::SUCCESS
}

/// Writes to stdout, treating a closed pipe (`comvs inspect … | head`) as success.
fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

fn summary_text(s: &CaptureSummary, capture: &Capture) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    macro_rules! println {
        ($($t:tt)*) => { let _ = writeln!(out, $($t)*); };
    }
    let fmt3 = |v: [f64; 3]| format!("({:.3}, {:.3}, {:.3})", v[0], v[1], v[2]);
    println!(
        "capture     {} ({:?}, {})",
        s.root,
        s.format,
        capture.model_path.display()
    );
    println!("cameras     {}", s.cameras);
    for c in &capture.cameras {
        println!(
            "  camera {}  {} {}x{}  {:?}",
            c.id,
            c.model.name(),
            c.width,
            c.height,
            c.params
        );
    }
    println!("images      {}", s.images);
    println!(
        "points3D    {} (mean track length {:.2})",
        s.points3d, s.mean_track_length
    );
    let b = &s.scene_bounds;
    if let (Some(lo), Some(hi)) = (b.points_min, b.points_max) {
        println!(
            "bounds      points {} .. {} (2nd-98th percentile)",
            fmt3(lo),
            fmt3(hi)
        );
    }
    println!(
        "            with cameras {} .. {}",
        fmt3(b.min),
        fmt3(b.max)
    );
    println!(
        "views       at max size {}, source views by {}:",
        s.max_size, s.view_selection
    );
    let width = s.views.iter().map(|v| v.name.len()).max().unwrap_or(0);
    for v in &s.views {
        let src: Vec<String> = v
            .source_views
            .iter()
            .zip(&v.source_scores)
            .map(|(n, sc)| format!("{n} ({sc:.2})"))
            .collect();
        let list = if src.is_empty() {
            "none (view will be skipped)".to_owned()
        } else {
            src.join(", ")
        };
        println!(
            "  {:width$}  {}x{}  -> {list}",
            v.name, v.size[0], v.size[1]
        );
    }
    out
}

fn gpu() -> ExitCode {
    match comvs_worker::gpu::Gpu::new() {
        Ok(g) => {
            println!("adapter   {}", g.adapter.name);
            println!("backend   {:?}", g.adapter.backend);
            println!(
                "type      {:?}{}",
                g.adapter.device_type,
                if g.is_cpu() {
                    " (CPU: timings are CPU timings)"
                } else {
                    ""
                }
            );
            println!("driver    {} {}", g.adapter.driver, g.adapter.driver_info);
            println!("features  {:?}", g.features);
            println!(
                "max storage buffer binding  {} bytes",
                g.limits.max_storage_buffer_binding_size
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
