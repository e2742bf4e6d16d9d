//! What a stage is (see the module above): its id, the events a run reports, its typed
//! metrics, the context it works in and the [`Stage`] trait every step implements.

use std::cell::OnceCell;
use std::path::{Path, PathBuf};

use comvs_core::scene::Capture;
use serde::Serialize;

use super::PipelineError;
use super::stages::FuseMetrics;
use crate::gpu::Gpu;
use crate::mesh::run::MeshMetrics;
use crate::mvs::run::MvsMetrics;
use crate::splat::train::TrainMetrics;

/// The stages a pipeline can hold, in pipeline order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StageId {
    Mvs,
    Train,
    Fuse,
    Mesh,
    Refine,
}

pub const STAGES: [StageId; 5] = [
    StageId::Mvs,
    StageId::Train,
    StageId::Fuse,
    StageId::Mesh,
    StageId::Refine,
];

impl StageId {
    pub fn name(self) -> &'static str {
        match self {
            StageId::Mvs => "mvs",
            StageId::Train => "train",
            StageId::Fuse => "fuse",
            StageId::Mesh => "mesh",
            StageId::Refine => "refine",
        }
    }

    pub fn parse(s: &str) -> Option<StageId> {
        STAGES.into_iter().find(|st| st.name() == s)
    }
}

impl std::fmt::Display for StageId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a run reports while it works.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// `fraction` of the whole run is done; `message` says what runs now.
    Progress {
        stage: StageId,
        fraction: f64,
        message: String,
    },
    /// Files (relative to WORK) a later run resumes from. `partial`: taken inside `stage`
    /// (the retry runs `stage` again, which continues from them); else `stage` finished.
    Checkpoint {
        stage: StageId,
        files: Vec<String>,
        partial: bool,
    },
}

/// A stage's typed metrics.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum StageMetrics {
    Mvs(Box<MvsMetrics>),
    Train(Box<TrainMetrics>),
    Fuse(Box<FuseMetrics>),
    Mesh(Box<MeshMetrics>),
    Refine(Box<crate::refine::run::RefineMetrics>),
}

/// What a stage sees of the run while it works.
pub struct StageContext<'a> {
    pub capture: &'a Capture,
    /// The run's work directory; stage paths are relative to it.
    pub work: &'a Path,
    pub(super) gpu: &'a OnceCell<Gpu>,
    pub(super) stage: StageId,
    /// The part of the whole run this stage covers, as (start, end) fractions.
    pub(super) span: (f64, f64),
    pub(super) on_event: &'a mut dyn FnMut(Event),
}

impl<'a> StageContext<'a> {
    /// The run's GPU, created on first use and shared by every stage.
    pub fn gpu(&self) -> Result<&'a Gpu, PipelineError> {
        if self.gpu.get().is_none() {
            let _ = self.gpu.set(Gpu::new()?);
        }
        Ok(self.gpu.get().expect("just set"))
    }

    /// Reports that `fraction` (0–1) of this stage is done.
    pub fn progress(&mut self, fraction: f64, message: String) {
        let (a, b) = self.span;
        (self.on_event)(Event::Progress {
            stage: self.stage,
            fraction: a + (b - a) * fraction.clamp(0.0, 1.0),
            message,
        });
    }

    /// A checkpoint inside this stage: `files` (relative to WORK, already written) let a
    /// later attempt continue this stage rather than start it again.
    pub fn checkpoint_partial(&mut self, files: Vec<String>) {
        (self.on_event)(Event::Checkpoint {
            stage: self.stage,
            files,
            partial: true,
        });
    }

    /// `rel` inside WORK (an absolute path stays as it is).
    pub fn path(&self, rel: impl AsRef<Path>) -> PathBuf {
        self.work.join(rel)
    }
}

/// One step of the pipeline. Paths are relative to WORK unless absolute (a user's file).
pub trait Stage {
    fn id(&self) -> StageId;
    /// Share of the run's progress, relative to the other stages of the run.
    fn weight(&self) -> f64;
    /// Files and folders it reads (written by earlier stages or given by the user).
    fn inputs(&self) -> Vec<PathBuf>;
    /// The results it publishes, relative to WORK.
    fn outputs(&self) -> Vec<String>;
    /// Everything it writes that a later stage may read (relative to WORK): its outputs and
    /// any folders beside them. A run does not look for these before they are made.
    fn produces(&self) -> Vec<String> {
        self.outputs()
    }
    /// After it finished: the files (relative to WORK) a later run needs to resume after it.
    fn checkpoint_files(&self, work: &Path) -> Result<Vec<String>, PipelineError>;
    fn run(&self, ctx: &mut StageContext) -> Result<StageMetrics, PipelineError>;
}
