//! `comvs`: the batch command line of CoMVS-GS. It parses arguments, runs the library and
//! prints; summaries, options and error classes live in the library. Exit status: 0 on
//! success, 2 for bad input (capture, options, input files), 1 for anything else. Here: the
//! arguments and the dispatch; `commands` runs each subcommand, `progress` draws on stderr,
//! `failure` maps errors to exit statuses.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use comvs_client::submit::{self, SubmitArgs};
use comvs_core::options::{OptionError, overrides};
use comvs_core::scene::DEFAULT_MAX_SIZE;
use serde_json::Value;
use tracing_subscriber::EnvFilter;

mod commands;
mod failure;
mod progress;

use commands::{
    MeshArgs, TrainArgs, fit_image, gpu, inspect, mesh_command, mvs_command, reconstruct,
    refine_mesh_command, train_command,
};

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
    Mesh(MeshArgs),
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
    Train(TrainArgs),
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
        Command::Mesh(a) => mesh_command(a),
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
        Command::Train(a) => train_command(a),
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
