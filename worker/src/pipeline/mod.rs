//! The reconstruction as an ordered list of stages (ARCHITECTURE.md, "Pipeline"). Every
//! command that computes something — `comvs mvs`, `comvs mesh`, `comvs reconstruct` and the
//! worker's jobs — builds a [`Pipeline`] and runs it; nothing calls a stage directly.
//!
//! A [`Stage`] declares what it reads and writes in the run's work directory WORK, which
//! files a later run needs to resume after it, and its share of the progress bar. The
//! pipeline runs the stages in order with one shared [`Gpu`] (created when a stage first asks
//! for it: meshing alone never does), turns each stage's progress into the run's, emits a
//! checkpoint after each stage (and whenever a stage checkpoints mid-way), and collects the
//! stages' typed metrics.
//!
//! The stages: `mvs` (PatchMatch, filtering, fusion), `train` (planar Gaussians with mutual
//! supervision: PatchMatch rounds feeding L_pm), `fuse` (the trained Gaussians' rendered depth
//! checked across views and fused with visibility) and `mesh` (graph cut or TSDF). `comvs
//! reconstruct` and service jobs run `mvs → train → fuse → mesh` (the full method; `mvs` is
//! left out with `init=sfm`) or, with `method=mvs-only`, `mvs → mesh`; `comvs train` runs
//! `mvs` when it needs points, then `train`.

use std::cell::OnceCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::options::{
    InitMethod, MeshMethod, MeshOptions, Method, OptionError, PatchMatchOptions, PipelineOptions,
};
use comvs_core::scene::Capture;
use serde::Serialize;

use crate::gpu::GpuError;
use crate::mesh::run::{MeshError, MeshMetrics};
use crate::mvs::patchmatch::MvsError;
use crate::mvs::run::MvsMetrics;
use crate::splat::train::{TrainError, TrainMetrics};

mod stage;
mod stages;
pub use stage::{Event, STAGES, Stage, StageContext, StageId, StageMetrics};
pub use stages::{
    DepthCheckpoint, FuseMetrics, FuseStage, MeshStage, MvsStage, RefineStage, TrainStage,
};

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Options(#[from] OptionError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Mvs(#[from] MvsError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Refine(#[from] crate::refine::run::RefineError),
    #[error("{}: {message}", path.display())]
    Points { path: PathBuf, message: String },
    #[error("MVS fused no points: the views do not overlap or the capture has no texture")]
    NoPoints,
    #[error(
        "cannot resume at stage {stage}: {} is missing from the work directory",
        path.display()
    )]
    MissingInput { stage: StageId, path: PathBuf },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl PipelineError {
    /// Bad input or options: another attempt cannot succeed (the CLI exits with 2).
    pub fn is_bad_input(&self) -> bool {
        match self {
            PipelineError::Options(_) | PipelineError::NoPoints => true,
            PipelineError::Mvs(e) => matches!(
                e,
                MvsError::Options(_) | MvsError::Load(_) | MvsError::Seed { .. }
            ),
            PipelineError::Mesh(e) => e.is_bad_input(),
            PipelineError::Train(e) => e.is_bad_input(),
            PipelineError::Refine(e) => e.is_bad_input(),
            PipelineError::Points { .. } => true,
            PipelineError::Gpu(_)
            | PipelineError::MissingInput { .. }
            | PipelineError::Io { .. } => false,
        }
    }

    /// Anything else (GPU, I/O): another attempt may succeed.
    pub fn retryable(&self) -> bool {
        !self.is_bad_input()
    }

    /// The CLI's exit status: 2 for bad input, 1 for everything else.
    pub fn exit_code(&self) -> u8 {
        if self.is_bad_input() { 2 } else { 1 }
    }
}

pub(crate) fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// metrics.json of a whole reconstruction: the mesh metrics at the top level (as `comvs
/// mesh` writes them), the MVS metrics under `mvs`, seconds per stage, and the stage a
/// resumed run started after.
#[derive(Debug, Clone, Serialize)]
pub struct RunMetrics {
    #[serde(flatten)]
    pub mesh: Option<Box<MeshMetrics>>,
    pub mvs: Option<Box<MvsMetrics>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub train: Option<Box<TrainMetrics>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuse: Option<Box<FuseMetrics>>,
    /// The photometric refinement. The top level's `faces` and `vertices` then count the
    /// refined mesh (the one published); the graph cut's are `refine.faces_before` and
    /// `refine.vertices_before`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refine: Option<Box<crate::refine::run::RefineMetrics>>,
    /// `full` or `mvs-only`.
    pub method: &'static str,
    pub stage_seconds: BTreeMap<String, f64>,
    pub resumed_after: Option<StageId>,
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// Result files relative to WORK (the last stage's, plus the run's metrics.json).
    pub files: Vec<String>,
    pub metrics: RunMetrics,
}

/// Stages in pipeline order over one capture and work directory.
pub struct Pipeline {
    stages: Vec<Box<dyn Stage>>,
    /// Write the combined [`RunMetrics`] to `WORK/metrics.json` at the end.
    run_metrics: bool,
    method: Method,
}

impl Pipeline {
    pub fn new(stages: Vec<Box<dyn Stage>>) -> Self {
        debug_assert!(
            stages.windows(2).all(|w| w[0].id() < w[1].id()),
            "stages in pipeline order"
        );
        Self {
            stages,
            run_metrics: false,
            method: Method::Full,
        }
    }

    /// `comvs mvs`: MVS into WORK.
    pub fn mvs(options: PatchMatchOptions) -> Self {
        Self::new(vec![Box::new(MvsStage {
            options,
            dir: String::new(),
            checkpoint_depth_maps: DepthCheckpoint::None,
        })])
    }

    /// `comvs mesh`: meshing of the user's points (or depth maps) into WORK.
    pub fn mesh(options: MeshOptions, points: PathBuf, depth: Option<PathBuf>) -> Self {
        Self::new(vec![Box::new(MeshStage {
            options,
            points,
            depth,
            dir: String::new(),
        })])
    }

    /// `comvs train`: MVS into `WORK/mvs/` when MVS init has no points given (and nothing to
    /// resume), then training into WORK.
    pub fn train(
        options: &PipelineOptions,
        points: Option<PathBuf>,
        resume: Option<PathBuf>,
    ) -> Self {
        let mvs_init = options.train.init == InitMethod::Mvs;
        let needs_mvs = mvs_init && points.is_none() && resume.is_none();
        let mut stages: Vec<Box<dyn Stage>> = Vec::new();
        if needs_mvs {
            stages.push(Box::new(MvsStage {
                options: options.mvs.clone(),
                dir: "mvs".into(),
                checkpoint_depth_maps: DepthCheckpoint::None,
            }));
        }
        let points = if needs_mvs {
            Some(PathBuf::from("mvs/fused.ply"))
        } else if mvs_init {
            points
        } else {
            None
        };
        stages.push(Box::new(TrainStage {
            options: options.train.clone(),
            points,
            dir: String::new(),
            resume,
            refine: Some(options.mvs.clone()),
        }));
        Self::new(stages)
    }

    /// `comvs reconstruct` and service jobs, by `options.method`:
    /// - full: MVS into `WORK/mvs/` (with `init=mvs`), training into `WORK/train/`, fusion of
    ///   the rendered depth into `WORK/fuse/`, meshing into WORK;
    /// - mvs-only: MVS into `WORK/mvs/`, meshing of its points into WORK;
    /// - with `refine`: the mesh into `WORK/mesh/`, its refinement into WORK (its metrics in
    ///   `WORK/refine/`);
    ///
    /// with the combined metrics.json.
    pub fn reconstruct(options: &PipelineOptions) -> Self {
        let tsdf = options.mesh.method == MeshMethod::Tsdf;
        let mut stages: Vec<Box<dyn Stage>> = Vec::new();
        let points = match options.method {
            Method::MvsOnly => {
                stages.push(Box::new(MvsStage {
                    options: options.mvs.clone(),
                    dir: "mvs".into(),
                    checkpoint_depth_maps: if tsdf {
                        DepthCheckpoint::All
                    } else {
                        DepthCheckpoint::None
                    },
                }));
                PathBuf::from("mvs/fused.ply")
            }
            Method::Full => {
                let mvs_init = options.train.init == InitMethod::Mvs;
                // The fuse stage reads the MVS depth maps (fill-only) after a resume too.
                let fill_only = mvs_init
                    && options.mesh.fuse_mvs_points
                    && options.mesh.fuse_fill_only
                    && !tsdf;
                if mvs_init {
                    stages.push(Box::new(MvsStage {
                        options: options.mvs.clone(),
                        dir: "mvs".into(),
                        checkpoint_depth_maps: if fill_only {
                            DepthCheckpoint::Depth
                        } else {
                            DepthCheckpoint::None
                        },
                    }));
                }
                stages.push(Box::new(TrainStage {
                    options: options.train.clone(),
                    points: mvs_init.then(|| PathBuf::from("mvs/fused.ply")),
                    dir: "train".into(),
                    resume: None,
                    refine: Some(options.mvs.clone()),
                }));
                stages.push(Box::new(FuseStage {
                    options: PatchMatchOptions {
                        max_size: options.mesh.max_size,
                        ..options.mvs.clone()
                    },
                    splats: PathBuf::from("train/splats.ply"),
                    dir: "fuse".into(),
                    write_depth: tsdf,
                    patchmatch: options
                        .mesh
                        .fuse_patchmatch
                        .then_some(options.mesh.fuse_min_confidence),
                    mvs_points: (mvs_init && options.mesh.fuse_mvs_points)
                        .then(|| PathBuf::from("mvs/fused.ply")),
                    masks: options.mesh.fuse_masks,
                    mvs_depth: fill_only.then(|| PathBuf::from("mvs/depth")),
                }));
                PathBuf::from("fuse/fused.ply")
            }
        };
        let depth = points.parent().expect("in a folder").join("depth");
        // With the refinement, the graph-cut mesh goes to WORK/mesh/ and the refined one to
        // WORK.
        let refine = options.refine.as_ref();
        let mut mesh = options.mesh.clone();
        if refine.is_some() {
            // The refinement remeshes what it is given: its own `simplify_error` bounds the
            // published mesh, and the graph cut's goes to it whole.
            mesh.simplify_error = 0.0;
        }
        stages.push(Box::new(MeshStage {
            options: mesh,
            points,
            depth: tsdf.then_some(depth),
            dir: if refine.is_some() {
                "mesh".into()
            } else {
                String::new()
            },
        }));
        if let Some(r) = refine {
            stages.push(Box::new(RefineStage {
                options: r.clone(),
                mesh: PathBuf::from("mesh/mesh.ply"),
            }));
        }
        let mut p = Self::new(stages);
        p.run_metrics = true;
        p.method = options.method;
        p
    }

    pub fn stages(&self) -> impl Iterator<Item = StageId> + '_ {
        self.stages.iter().map(|s| s.id())
    }

    /// Runs the stages after `resume_after` (all when None). A resumed run first checks that
    /// the inputs of the stages it runs are in WORK.
    pub fn run(
        &self,
        capture: &Capture,
        work: &Path,
        resume_after: Option<StageId>,
        on_event: &mut dyn FnMut(Event),
    ) -> Result<Outputs, PipelineError> {
        std::fs::create_dir_all(work).map_err(io_error(work))?;
        let todo: Vec<&dyn Stage> = self
            .stages
            .iter()
            .map(|s| s.as_ref())
            .filter(|s| resume_after.is_none_or(|r| s.id() > r))
            .collect();
        if resume_after.is_some() {
            // Inputs an earlier stage of this run makes are not looked for.
            let mut made: Vec<PathBuf> = Vec::new();
            for s in &todo {
                for input in s.inputs() {
                    let path = work.join(&input);
                    if !made.contains(&input) && !path.exists() {
                        return Err(PipelineError::MissingInput {
                            stage: s.id(),
                            path: input,
                        });
                    }
                }
                made.extend(s.produces().into_iter().map(PathBuf::from));
            }
        }
        let total: f64 = self
            .stages
            .iter()
            .map(|s| s.weight())
            .sum::<f64>()
            .max(1e-9);
        let gpu = OnceCell::new();
        let mut metrics = RunMetrics {
            mesh: None,
            mvs: None,
            train: None,
            fuse: None,
            refine: None,
            method: self.method.name(),
            stage_seconds: BTreeMap::new(),
            resumed_after: resume_after,
        };
        let mut done_weight: f64 = self
            .stages
            .iter()
            .filter(|s| resume_after.is_some_and(|r| s.id() <= r))
            .map(|s| s.weight())
            .sum();
        for stage in &todo {
            let t = Instant::now();
            let start = done_weight / total;
            done_weight += stage.weight();
            let mut ctx = StageContext {
                capture,
                work,
                gpu: &gpu,
                stage: stage.id(),
                span: (start, done_weight / total),
                on_event,
            };
            match stage.run(&mut ctx)? {
                StageMetrics::Mvs(m) => metrics.mvs = Some(m),
                StageMetrics::Train(m) => metrics.train = Some(m),
                StageMetrics::Fuse(m) => metrics.fuse = Some(m),
                StageMetrics::Mesh(m) => metrics.mesh = Some(m),
                StageMetrics::Refine(m) => metrics.refine = Some(m),
            }
            metrics
                .stage_seconds
                .insert(stage.id().name().into(), t.elapsed().as_secs_f64());
            on_event(Event::Checkpoint {
                stage: stage.id(),
                files: stage.checkpoint_files(work)?,
                partial: false,
            });
        }
        let mut files = self.stages.last().map(|s| s.outputs()).unwrap_or_default();
        if self.run_metrics {
            // Stages a resumed run skipped: their metrics come from their checkpoints.
            fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
                serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
            }
            let has = |id: StageId| self.stages.iter().any(|s| s.id() == id);
            if metrics.mvs.is_none() && has(StageId::Mvs) {
                metrics.mvs = read(&work.join("mvs/metrics.json"));
            }
            if metrics.train.is_none() && has(StageId::Train) {
                metrics.train = read(&work.join("train/metrics.json"));
            }
            if metrics.fuse.is_none() && has(StageId::Fuse) {
                metrics.fuse = read(&work.join("fuse/metrics.json"));
            }
            // With the refinement the graph cut's mesh and metrics are in WORK/mesh/.
            if metrics.mesh.is_none() && has(StageId::Mesh) && has(StageId::Refine) {
                metrics.mesh = read(&work.join("mesh/metrics.json"));
            }
            let path = work.join("metrics.json");
            let mut json = serde_json::to_value(&metrics).expect("json");
            if let (Some(r), true) = (&metrics.refine, metrics.mesh.is_some()) {
                // The top level counts the published mesh: the refined one.
                json["faces"] = r.faces_after.into();
                json["vertices"] = r.vertices_after.into();
            }
            std::fs::write(&path, serde_json::to_string_pretty(&json).expect("json"))
                .map_err(io_error(&path))?;
            if !files.iter().any(|f| f == "metrics.json") {
                files.push("metrics.json".into());
            }
        }
        Ok(Outputs { files, metrics })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    /// A stage that counts to 3, checkpointing after each count, and continues from its
    /// checkpoint: the shape training will have.
    struct Counter {
        stop_at: Option<u32>,
        /// The count each run started from.
        runs: Rc<RefCell<Vec<u32>>>,
    }

    impl Stage for Counter {
        fn id(&self) -> StageId {
            StageId::Mvs
        }
        fn weight(&self) -> f64 {
            1.0
        }
        fn inputs(&self) -> Vec<PathBuf> {
            Vec::new()
        }
        fn outputs(&self) -> Vec<String> {
            vec!["count.txt".into()]
        }
        fn checkpoint_files(&self, _: &Path) -> Result<Vec<String>, PipelineError> {
            Ok(vec!["count.txt".into()])
        }
        fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError> {
            let path = ctx.path("count.txt");
            let mut n: u32 = std::fs::read_to_string(&path)
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(0);
            self.runs.borrow_mut().push(n);
            while n < 3 {
                if self.stop_at == Some(n) {
                    return Err(PipelineError::Io {
                        path,
                        source: std::io::Error::other("killed"),
                    });
                }
                n += 1;
                std::fs::write(&path, n.to_string()).unwrap();
                ctx.progress(n as f64 / 3.0, format!("{n}/3"));
                ctx.checkpoint_partial(vec!["count.txt".into()]);
            }
            Err(PipelineError::NoPoints)
        }
    }

    fn capture() -> Capture {
        Capture::open_with(
            comvs_core::testing::sample(),
            comvs_core::scene::ImageCheck::Header,
        )
        .unwrap()
    }

    #[test]
    fn a_stage_checkpoints_mid_way_and_continues_from_it() {
        let work = tempfile::tempdir().unwrap();
        let capture = capture();
        let runs = Rc::new(RefCell::new(Vec::new()));
        let first = Pipeline::new(vec![Box::new(Counter {
            stop_at: Some(2),
            runs: runs.clone(),
        })]);
        let mut events = Vec::new();
        let e = first
            .run(&capture, work.path(), None, &mut |e| events.push(e))
            .unwrap_err();
        assert!(e.retryable(), "{e}");
        let partial: Vec<_> = events
            .iter()
            .filter(|e| matches!(e, Event::Checkpoint { partial: true, .. }))
            .collect();
        assert_eq!(partial.len(), 2);
        let fractions: Vec<f64> = events
            .iter()
            .filter_map(|e| match e {
                Event::Progress { fraction, .. } => Some(*fraction),
                _ => None,
            })
            .collect();
        assert!(fractions.windows(2).all(|w| w[0] <= w[1]), "{fractions:?}");

        // The retry runs the stage again, which continues at 2 instead of 0.
        let again = Pipeline::new(vec![Box::new(Counter {
            stop_at: None,
            runs: runs.clone(),
        })]);
        let _ = again.run(&capture, work.path(), None, &mut |_| {});
        assert_eq!(*runs.borrow(), vec![0, 2]);
        assert_eq!(
            std::fs::read_to_string(work.path().join("count.txt")).unwrap(),
            "3"
        );
    }

    #[test]
    fn a_resumed_run_checks_its_inputs_and_skips_finished_stages() {
        let work = tempfile::tempdir().unwrap();
        let capture = capture();
        let opts = PipelineOptions {
            method: Method::MvsOnly,
            ..PipelineOptions::preset("fast").unwrap()
        };
        let p = Pipeline::reconstruct(&opts);
        assert_eq!(
            p.stages().collect::<Vec<_>>(),
            [StageId::Mvs, StageId::Mesh, StageId::Refine]
        );
        let e = p
            .run(&capture, work.path(), Some(StageId::Mvs), &mut |_| {})
            .unwrap_err();
        assert!(
            matches!(&e, PipelineError::MissingInput { stage: StageId::Mesh, path } if path.ends_with("fused.ply")),
            "{e}"
        );
        // The full pipeline resumed after MVS needs MVS's points, not what training will make.
        let full = Pipeline::reconstruct(&PipelineOptions::preset("quick").unwrap());
        let e = full
            .run(&capture, work.path(), Some(StageId::Mvs), &mut |_| {})
            .unwrap_err();
        assert!(
            matches!(&e, PipelineError::MissingInput { stage: StageId::Train, path } if path.ends_with("mvs/fused.ply")),
            "{e}"
        );
        // TSDF on the rendered depth resumed after training: the fuse stage makes fuse/depth.
        let tsdf = PipelineOptions::from_strings(&["mesh.method=tsdf".to_string()]).unwrap();
        let e = Pipeline::reconstruct(&tsdf)
            .run(&capture, work.path(), Some(StageId::Train), &mut |_| {})
            .unwrap_err();
        assert!(
            matches!(&e, PipelineError::MissingInput { stage: StageId::Fuse, path } if path.ends_with("train/splats.ply")),
            "{e}"
        );
        // The refinement resumed after meshing needs the graph-cut mesh.
        let e = p
            .run(&capture, work.path(), Some(StageId::Mesh), &mut |_| {})
            .unwrap_err();
        assert!(
            matches!(&e, PipelineError::MissingInput { stage: StageId::Refine, path } if path.ends_with("mesh/mesh.ply")),
            "{e}"
        );
        // After the last stage there is nothing left to run.
        let out = p
            .run(&capture, work.path(), Some(StageId::Refine), &mut |_| {})
            .unwrap();
        assert!(out.metrics.stage_seconds.is_empty());
    }

    #[test]
    fn a_run_resumed_after_meshing_reports_the_graph_cut_from_its_checkpoint() {
        let work = tempfile::tempdir().unwrap();
        let capture = Capture::open(comvs_core::testing::sample()).unwrap();
        let centres: Vec<[f64; 3]> = capture.images.iter().map(|i| i.pose.centre()).collect();
        let points = work.path().join("points.ply");
        crate::mesh::run::tests::sphere_cloud(&centres)
            .write_fused(&points)
            .unwrap();
        // What the mesh stage of an earlier attempt left in WORK/mesh/.
        let (_, graph_cut) = crate::mesh::run::run(
            &capture,
            &points,
            None,
            &comvs_core::options::MeshOptions::default(),
            &work.path().join("mesh"),
        )
        .unwrap();
        let opts = PipelineOptions {
            method: Method::MvsOnly,
            ..PipelineOptions::from_strings(&["preset=quick".to_string()]).unwrap()
        };
        let out = Pipeline::reconstruct(&opts)
            .run(&capture, work.path(), Some(StageId::Mesh), &mut |_| {})
            .unwrap();
        assert_eq!(
            out.metrics.stage_seconds.keys().collect::<Vec<_>>(),
            ["refine"]
        );
        let mesh = out.metrics.mesh.as_ref().expect("the graph cut's metrics");
        assert_eq!(mesh.tetrahedra, graph_cut.tetrahedra);
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(work.path().join("metrics.json")).unwrap(),
        )
        .unwrap();
        let refine = out.metrics.refine.as_ref().expect("refined");
        assert_eq!(json["tetrahedra"], graph_cut.tetrahedra);
        assert_eq!(
            json["faces"], refine.faces_after,
            "the published mesh is the refined one"
        );
    }

    #[test]
    fn the_ablations_are_one_option_away() {
        let build = |opts: &[&str]| {
            let o = PipelineOptions::from_strings(
                &opts.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
            )
            .unwrap();
            let p = Pipeline::reconstruct(&o);
            let inputs: Vec<PathBuf> = p.stages.iter().flat_map(|s| s.inputs()).collect();
            (o, p.stages().collect::<Vec<_>>(), inputs)
        };
        use StageId::*;
        let (full, stages, inputs) = build(&["preset=fast"]);
        assert_eq!(stages, [Mvs, Train, Fuse, Mesh, Refine]);
        assert!(inputs.contains(&PathBuf::from("mesh/mesh.ply")));
        assert!(full.train.mutual_supervision());
        assert!(inputs.contains(&PathBuf::from("fuse/fused.ply")));
        let (_, stages, inputs) = build(&["preset=fast", "init=sfm"]);
        assert_eq!(stages, [Train, Fuse, Mesh, Refine], "no MVS for SfM init");
        assert!(!inputs.contains(&PathBuf::from("mvs/fused.ply")));
        let (o, stages, _) = build(&["preset=fast", "patchmatch=false"]);
        assert_eq!(stages, [Mvs, Train, Fuse, Mesh, Refine]);
        assert!(!o.train.mutual_supervision());
        let (_, _, inputs) = build(&["preset=fast", "mesh.method=tsdf"]);
        assert!(
            inputs.contains(&PathBuf::from("fuse/depth")),
            "TSDF on the rendered depth: {inputs:?}"
        );
        let (_, stages, inputs) = build(&["preset=fast", "method=mvs-only"]);
        assert_eq!(stages, [Mvs, Mesh, Refine]);
        let (_, stages, _) = build(&["preset=fast", "refine=false"]);
        assert_eq!(
            stages,
            [Mvs, Train, Fuse, Mesh],
            "the graph-cut mesh is the result"
        );
        assert!(inputs.contains(&PathBuf::from("mvs/fused.ply")));
        for (bad, key) in [
            ("method=both", "method"),
            ("patchmatch=maybe", "patchmatch"),
            ("init=colmap", "init"),
        ] {
            let e = PipelineOptions::from_strings(&[bad.to_string()]).unwrap_err();
            assert_eq!(e.key, key, "{bad}: {e}");
        }
    }

    #[test]
    fn errors_say_whether_the_input_is_at_fault() {
        assert_eq!(PipelineError::NoPoints.exit_code(), 2);
        let io = PipelineError::Io {
            path: "x".into(),
            source: std::io::Error::other("disk"),
        };
        assert_eq!(io.exit_code(), 1);
        assert!(io.retryable());
        let opt = PipelineError::Options(OptionError::new("k", "bad"));
        assert!(!opt.retryable());
    }
}
