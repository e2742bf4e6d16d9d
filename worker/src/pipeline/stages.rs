//! The stages of the reconstruction (ARCHITECTURE.md, "Pipeline"): what each reads and
//! writes in WORK, its checkpoint, and how it calls its module.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::data::PointCloud;
use comvs_core::options::{InitMethod, MeshMethod, MeshOptions, PatchMatchOptions, TrainOptions};
use comvs_core::scene::{Capture, ViewGeometry};
use serde::Serialize;

use super::{PipelineError, Stage, StageContext, StageId, StageMetrics, io_error};
use crate::mvs::filter::FilterStats;
use crate::mvs::patchmatch::MvsStage as MvsStep;
use crate::splat::train::{DepthRefiner, Start, has_checkpoint};

/// MVS: PatchMatch depth + normal maps, filtering, fusion → `WORK/DIR/` (see
/// [`crate::mvs::run`] for the files).
pub struct MvsStage {
    pub options: PatchMatchOptions,
    /// Folder under WORK for the outputs ("" for WORK itself).
    pub dir: String,
    /// Which depth maps the checkpoint keeps for the stages after it.
    pub checkpoint_depth_maps: DepthCheckpoint,
}

/// The MVS maps a checkpoint keeps, so a job resumed elsewhere has what later stages read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthCheckpoint {
    None,
    /// `NAME.depth.pfm` only: the full method's fuse stage reads where MVS has depth
    /// (`mesh.fuse_fill_only`).
    Depth,
    /// Depth, normals and confidence: a TSDF mesh integrates them.
    All,
}

impl MvsStage {
    fn rel(&self, name: &str) -> String {
        in_dir(&self.dir, name)
    }
}

impl Stage for MvsStage {
    fn id(&self) -> StageId {
        StageId::Mvs
    }

    fn weight(&self) -> f64 {
        0.9
    }

    fn inputs(&self) -> Vec<PathBuf> {
        Vec::new()
    }

    fn outputs(&self) -> Vec<String> {
        [
            "fused.ply",
            "fused.ply.vis",
            "fused.ply.conf",
            "metrics.json",
        ]
        .map(|f| self.rel(f))
        .into()
    }

    fn produces(&self) -> Vec<String> {
        let mut all = self.outputs();
        all.push(self.rel("depth"));
        all
    }

    fn checkpoint_files(&self, work: &Path) -> Result<Vec<String>, PipelineError> {
        let mut files = vec![self.rel("metrics.json")];
        files.extend(list(work, &self.rel(""), |n| n.starts_with("fused.ply"))?);
        match self.checkpoint_depth_maps {
            DepthCheckpoint::None => {}
            DepthCheckpoint::Depth => files.extend(list(work, &self.rel("depth"), |n| {
                n.ends_with(".depth.pfm")
            })?),
            DepthCheckpoint::All => files.extend(list(work, &self.rel("depth"), |_| true)?),
        }
        Ok(files)
    }

    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
        let gpu = ctx.gpu()?;
        let out = ctx.path(&self.dir);
        let capture = ctx.capture;
        let mut progress = |step: MvsStep, done: usize, total: usize| {
            let (a, b, name) = match step {
                MvsStep::Load => (0.0, 0.1, "loading views"),
                MvsStep::Photometric => (0.1, 0.6, "patchmatch"),
                MvsStep::Geometric => (0.6, 0.9, "geometric consistency"),
                MvsStep::Refine => (0.1, 0.9, "refining"),
                MvsStep::Fusion => (0.9, 1.0, "fusing"),
            };
            let within = a + (b - a) * done as f64 / total.max(1) as f64;
            ctx.progress(within, format!("{name} {done}/{total}"));
        };
        let result = crate::mvs::run::run(gpu, capture, &self.options, &out, &mut progress)?;
        if result.cloud.is_empty() {
            return Err(PipelineError::NoPoints);
        }
        Ok(StageMetrics::Mvs(Box::new(result.metrics)))
    }
}

/// Training: planar Gaussians from fused points (MVS init) or the sparse points (SfM init)
/// → `WORK/DIR/splats.ply`, `metrics.json`, `renders/`; checkpoints in `WORK/DIR/checkpoint/`
/// every `checkpoint_every` iterations, which a re-run of the stage continues from.
pub struct TrainStage {
    pub options: TrainOptions,
    /// Fused points with normals for `init=mvs`.
    pub points: Option<PathBuf>,
    /// Folder under WORK for the outputs ("" for WORK itself).
    pub dir: String,
    /// An explicit checkpoint folder to continue from (`comvs train --resume`).
    pub resume: Option<PathBuf>,
    /// The MVS options of mutual supervision's PatchMatch rounds (none: no rounds, no L_pm).
    pub refine: Option<PatchMatchOptions>,
}

impl TrainStage {
    fn rel(&self, name: &str) -> String {
        in_dir(&self.dir, name)
    }
}

impl Stage for TrainStage {
    fn id(&self) -> StageId {
        StageId::Train
    }

    fn weight(&self) -> f64 {
        // Training dominates a run that has it.
        2.0
    }

    fn inputs(&self) -> Vec<PathBuf> {
        self.points.iter().cloned().collect()
    }

    fn outputs(&self) -> Vec<String> {
        vec![self.rel("splats.ply"), self.rel("metrics.json")]
    }

    fn checkpoint_files(&self, work: &Path) -> Result<Vec<String>, PipelineError> {
        Ok([self.rel("splats.ply"), self.rel("metrics.json")]
            .into_iter()
            .filter(|f| work.join(f).is_file())
            .collect())
    }

    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
        let gpu = ctx.gpu()?;
        let out = ctx.path(&self.dir);
        let cloud = match (&self.points, self.options.init) {
            (Some(p), InitMethod::Mvs) => {
                let path = ctx.path(p);
                Some(
                    PointCloud::read_ply(&path).map_err(|e| PipelineError::Points {
                        path: path.clone(),
                        message: e.to_string(),
                    })?,
                )
            }
            _ => None,
        };
        // An explicit resume folder, or the stage's own checkpoint from an interrupted attempt.
        let resume = self
            .resume
            .clone()
            .or_else(|| has_checkpoint(&out).then(|| out.clone()));
        let start = match &resume {
            Some(dir) => Start::Resume(dir),
            None => Start::Init(cloud.as_ref()),
        };
        let capture = ctx.capture;
        // The multi-view terms compare each view with the view selection's source views.
        let selection_options = comvs_core::options::ViewSelectionOptions::default();
        let geometries = capture.views(self.options.max_size);
        let selection = crate::mvs::view_selection::select_source_views(
            capture,
            &geometries,
            &selection_options,
        );
        let sources: Vec<Vec<usize>> = selection
            .sources
            .iter()
            .map(|s| s.iter().map(|v| v.index).collect())
            .collect();
        let dir = self.dir.clone();
        let mut refiner = match &self.refine {
            Some(mvs) if self.options.mutual_supervision() => {
                Some(crate::mutual::PatchMatchRefiner::new(
                    gpu,
                    capture,
                    self.options.max_size,
                    mvs,
                    self.options.refine.min_confidence,
                )?)
            }
            _ => None,
        };
        // Both callbacks report through the context, each at once: a checkpoint must reach
        // the worker (and the server) while training goes on, not when it ends.
        let ctx = std::cell::RefCell::new(ctx);
        let result = crate::splat::train::train(
            gpu,
            capture,
            &self.options,
            &sources,
            start,
            &out,
            refiner.as_mut().map(|r| r as &mut dyn DepthRefiner),
            &mut |f: f64, m: String| ctx.borrow_mut().progress(f, m),
            &mut |files: Vec<String>| {
                let files = files.iter().map(|f| in_dir(&dir, f)).collect();
                ctx.borrow_mut().checkpoint_partial(files);
            },
        );
        Ok(StageMetrics::Train(Box::new(result?.metrics)))
    }
}

/// What the `fuse` stage records (`WORK/DIR/metrics.json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct FuseMetrics {
    pub views: usize,
    pub width: u32,
    pub height: u32,
    pub splats: usize,
    pub pixels_total: usize,
    pub pixels_kept: usize,
    /// All the points written, `points_from_mvs` of them the MVS stage's.
    pub points_fused: usize,
    #[serde(default)]
    pub points_from_mvs: usize,
    /// Pixels kept by the filter but left out because the MVS maps have depth there
    /// (`mesh.fuse_fill_only`).
    #[serde(default)]
    pub pixels_left_to_mvs: usize,
    pub mean_views_per_point: f64,
    pub seconds: f64,
    pub per_view: Vec<FilterStats>,
}

/// The final surface's points: the trained Gaussians (`splats`) rendered for every view at the
/// MVS size, checked across views and fused with visibility → `WORK/DIR/fused.ply` (+ `.vis`,
/// `.conf`), `metrics.json`, and with `write_depth` the filtered maps in `depth/` (for TSDF).
pub struct FuseStage {
    /// Filtering and fusion options, and the size to render at.
    pub options: PatchMatchOptions,
    pub splats: PathBuf,
    pub dir: String,
    pub write_depth: bool,
    /// Refine the renders with one seeded PatchMatch round before fusing, keeping pixels
    /// above this confidence (`mesh.fuse_patchmatch`); `None` fuses the renders as they are.
    pub patchmatch: Option<f32>,
    /// Fused MVS points (with `.vis`) added to the rendered ones (`mesh.fuse_mvs_points`).
    pub mvs_points: Option<PathBuf>,
    /// The capture's masks bound the fused pixels (`mesh.fuse_masks`).
    pub masks: bool,
    /// The MVS stage's depth maps: where they have depth, the renders are not fused
    /// (`mesh.fuse_fill_only`).
    pub mvs_depth: Option<PathBuf>,
}

impl FuseStage {
    fn rel(&self, name: &str) -> String {
        in_dir(&self.dir, name)
    }
}

impl Stage for FuseStage {
    fn id(&self) -> StageId {
        StageId::Fuse
    }

    fn weight(&self) -> f64 {
        0.1
    }

    fn inputs(&self) -> Vec<PathBuf> {
        let mut inputs = vec![self.splats.clone()];
        inputs.extend(self.mvs_points.clone());
        inputs.extend(self.mvs_depth.clone());
        inputs
    }

    fn outputs(&self) -> Vec<String> {
        [
            "fused.ply",
            "fused.ply.vis",
            "fused.ply.conf",
            "metrics.json",
        ]
        .map(|f| self.rel(f))
        .into()
    }

    fn produces(&self) -> Vec<String> {
        let mut all = self.outputs();
        if self.write_depth {
            all.push(self.rel("depth"));
        }
        all
    }

    fn checkpoint_files(&self, work: &Path) -> Result<Vec<String>, PipelineError> {
        let mut files = vec![self.rel("metrics.json")];
        files.extend(list(work, &self.dir, |n| n.starts_with("fused.ply"))?);
        if self.write_depth {
            files.extend(list(work, &self.rel("depth"), |_| true)?);
        }
        Ok(files)
    }

    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
        let t = Instant::now();
        let gpu = ctx.gpu()?;
        let path = ctx.path(&self.splats);
        let gaussians = crate::splat::gaussians::Gaussians::read_ply(&path).map_err(|e| {
            PipelineError::Points {
                path: path.clone(),
                message: e.to_string(),
            }
        })?;
        let on_device = gaussians.upload(gpu)?;
        let capture = ctx.capture;
        let covered = match &self.mvs_depth {
            Some(dir) => Some(covered_pixels(
                &ctx.path(dir),
                capture,
                &capture.views(self.options.max_size),
            )?),
            None => None,
        };
        let mut progress = |done: usize, total: usize| {
            ctx.progress(
                0.9 * done as f64 / total.max(1) as f64,
                format!("rendering depth {done}/{total}"),
            )
        };
        let mut fused = crate::mutual::fuse_renders(
            gpu,
            capture,
            &on_device,
            &self.options,
            &crate::mutual::RenderFusionOptions {
                patchmatch: self.patchmatch,
                masks: self.masks,
                covered: covered.as_deref(),
            },
            &mut progress,
        )?;
        let points_rendered = fused.cloud.len();
        if let Some(mvs) = &self.mvs_points {
            let path = ctx.path(mvs);
            let mvs = crate::mesh::run::load_points(&path, capture)?;
            if mvs.normals.len() != mvs.len() {
                return Err(PipelineError::Points {
                    path,
                    message: "the MVS points have no normals".into(),
                });
            }
            fused.cloud.append(mvs);
        }
        ctx.progress(0.95, "writing fused points".into());
        let out = ctx.path(&self.dir);
        std::fs::create_dir_all(&out).map_err(io_error(&out))?;
        if fused.cloud.is_empty() {
            return Err(PipelineError::NoPoints);
        }
        let ply = out.join("fused.ply");
        fused.cloud.write_fused(&ply).map_err(io_error(&ply))?;
        if self.write_depth {
            let dir = out.join("depth");
            std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
            for (i, m) in fused.maps.iter().enumerate() {
                if let Some(m) = m {
                    let stem = comvs_core::data::view_file_stem(&ctx.capture.images[i].name);
                    m.write_pfm(&dir, &stem).map_err(io_error(&dir))?;
                }
            }
        }
        let g0 = fused.geometries.first();
        let metrics = FuseMetrics {
            views: fused.geometries.len(),
            width: g0.map_or(0, |g| g.width),
            height: g0.map_or(0, |g| g.height),
            splats: gaussians.len(),
            pixels_total: fused.filter.iter().map(|f| f.pixels).sum(),
            pixels_kept: fused.filter.iter().map(|f| f.kept).sum(),
            points_fused: fused.cloud.len(),
            points_from_mvs: fused.cloud.len() - points_rendered,
            pixels_left_to_mvs: fused.left_to_others,
            mean_views_per_point: fused.cloud.visibility.iter().map(Vec::len).sum::<usize>() as f64
                / fused.cloud.len().max(1) as f64,
            seconds: t.elapsed().as_secs_f64(),
            per_view: fused.filter,
        };
        let path = out.join("metrics.json");
        std::fs::write(&path, serde_json::to_string_pretty(&metrics).expect("json"))
            .map_err(io_error(&path))?;
        tracing::info!(
            points = metrics.points_fused,
            seconds = metrics.seconds,
            "rendered depth fused"
        );
        Ok(StageMetrics::Fuse(Box::new(metrics)))
    }
}

/// Per view at the size of `views`, the pixels where `DIR/NAME.depth.pfm` has a depth
/// (nearest pixel of the map when its size differs); a view without a map covers nothing.
fn covered_pixels(
    dir: &Path,
    capture: &Capture,
    views: &[ViewGeometry],
) -> Result<Vec<Vec<bool>>, PipelineError> {
    let mut covered = Vec::with_capacity(views.len());
    for (img, g) in capture.images.iter().zip(views) {
        let (w, h) = (g.width as usize, g.height as usize);
        let path = comvs_core::data::depth_path(dir, &img.name);
        if !path.exists() {
            covered.push(vec![false; w * h]);
            continue;
        }
        let pfm = comvs_core::formats::pfm::read_pfm(&path).map_err(io_error(&path))?;
        let (mw, mh) = (pfm.width as usize, pfm.height as usize);
        if pfm.channels != 1 || mw == 0 || mh == 0 {
            return Err(PipelineError::Points {
                path,
                message: format!("{mw}x{mh}x{}, expected one channel", pfm.channels),
            });
        }
        let mut c = Vec::with_capacity(w * h);
        for y in 0..h {
            let my = (y * mh / h).min(mh - 1);
            for x in 0..w {
                let mx = (x * mw / w).min(mw - 1);
                let d = pfm.data[my * mw + mx];
                c.push(d.is_finite() && d > 0.0);
            }
        }
        covered.push(c);
    }
    Ok(covered)
}

/// Meshing: graph cut over fused points with visibility (or TSDF over depth maps) →
/// `WORK/mesh.glb`, `WORK/mesh.ply`, `WORK/metrics.json`.
pub struct MeshStage {
    pub options: MeshOptions,
    /// The fused points (`.vis` beside them).
    pub points: PathBuf,
    /// Depth maps for TSDF (default: `depth/` beside the points).
    pub depth: Option<PathBuf>,
    /// Folder under WORK for the outputs ("" for WORK itself; `mesh` when a refinement
    /// follows, which then resumes from them).
    pub dir: String,
}

impl Stage for MeshStage {
    fn id(&self) -> StageId {
        StageId::Mesh
    }

    fn weight(&self) -> f64 {
        0.1
    }

    fn inputs(&self) -> Vec<PathBuf> {
        match self.options.method {
            MeshMethod::Graphcut => vec![
                self.points.clone(),
                comvs_core::data::point_cloud::visibility_path(&self.points),
            ],
            MeshMethod::Tsdf => vec![self.depth_dir()],
        }
    }

    fn outputs(&self) -> Vec<String> {
        ["mesh.glb", "mesh.ply", "metrics.json"]
            .map(|f| in_dir(&self.dir, f))
            .into()
    }

    fn checkpoint_files(&self, _work: &Path) -> Result<Vec<String>, PipelineError> {
        if self.dir.is_empty() {
            // The mesh is the result: nothing later to resume.
            return Ok(Vec::new());
        }
        Ok(self.outputs())
    }

    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
        let method = match self.options.method {
            MeshMethod::Graphcut => "graph cut",
            MeshMethod::Tsdf => "tsdf",
        };
        ctx.progress(0.0, format!("meshing ({method})"));
        let points = ctx.path(&self.points);
        let depth = ctx.path(self.depth_dir());
        let depth = (self.options.method == MeshMethod::Tsdf).then_some(depth.as_path());
        let out = ctx.path(&self.dir);
        let (_, metrics) = crate::mesh::run::run(ctx.capture, &points, depth, &self.options, &out)?;
        Ok(StageMetrics::Mesh(Box::new(metrics)))
    }
}

impl MeshStage {
    fn depth_dir(&self) -> PathBuf {
        self.depth
            .clone()
            .unwrap_or_else(|| self.points.parent().unwrap_or(Path::new("")).join("depth"))
    }
}

/// Photometric refinement of the mesh stage's mesh → `WORK/mesh.glb`, `WORK/mesh.ply`, its
/// metrics in `WORK/refine/metrics.json` (see [`crate::refine`]).
pub struct RefineStage {
    pub options: comvs_core::options::RefineOptions,
    /// The mesh to refine, relative to WORK.
    pub mesh: PathBuf,
}

impl Stage for RefineStage {
    fn id(&self) -> StageId {
        StageId::Refine
    }

    fn weight(&self) -> f64 {
        0.4
    }

    fn inputs(&self) -> Vec<PathBuf> {
        vec![self.mesh.clone()]
    }

    fn outputs(&self) -> Vec<String> {
        ["mesh.glb", "mesh.ply"].map(String::from).into()
    }

    fn produces(&self) -> Vec<String> {
        let mut all = self.outputs();
        all.push("refine/metrics.json".into());
        all
    }

    fn checkpoint_files(&self, _work: &Path) -> Result<Vec<String>, PipelineError> {
        // The refined mesh is the result: nothing later to resume.
        Ok(Vec::new())
    }

    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
        ctx.progress(0.0, "refining the mesh".into());
        let mesh = ctx.path(&self.mesh);
        let dir = ctx.path("refine");
        let capture = ctx.capture;
        let gpu = crate::refine::run::lookup_gpu(ctx.gpu().ok());
        let mut progress = |f: f64, message: String| ctx.progress(f, message);
        let (_, metrics) = crate::refine::run::refine_files(
            capture,
            &mesh,
            &dir,
            &self.options,
            gpu,
            &mut progress,
        )?;
        // The refined mesh is the run's mesh; refine/ keeps the metrics.
        for name in ["mesh.glb", "mesh.ply"] {
            let (from, to) = (dir.join(name), ctx.path(name));
            std::fs::rename(&from, &to).map_err(io_error(&to))?;
        }
        Ok(StageMetrics::Refine(Box::new(metrics)))
    }
}

/// `name` inside the stage folder `dir` of WORK ("" for WORK itself).
pub(super) fn in_dir(dir: &str, name: &str) -> String {
    if dir.is_empty() {
        name.to_owned()
    } else {
        format!("{dir}/{name}")
    }
}

/// `dir/*` (relative to `work`) whose names pass `keep`, sorted, with `/` separators.
pub(super) fn list(
    work: &Path,
    dir: &str,
    keep: impl Fn(&str) -> bool,
) -> Result<Vec<String>, PipelineError> {
    let full = work.join(dir);
    let mut out = Vec::new();
    for e in std::fs::read_dir(&full).map_err(io_error(&full))?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if keep(&name) && e.path().is_file() {
            out.push(if dir.is_empty() {
                name
            } else {
                format!("{}/{name}", dir.trim_end_matches('/'))
            });
        }
    }
    out.sort();
    Ok(out)
}
