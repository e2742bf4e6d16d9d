//! Why a command failed, and so its exit status (0 ok, 2 bad input, 1 anything else).

use comvs_core::options::OptionError;
use comvs_core::scene::{Capture, ImageCheck};
use comvs_worker::pipeline::PipelineError;
use comvs_worker::refine::run::RefineError;
use std::path::{Path, PathBuf};

/// Exit status for bad input (as opposed to an internal failure).
pub(crate) const EXIT_INVALID_INPUT: u8 = 2;

/// Why a command failed, and so its exit status.
pub(crate) enum Failure {
    Capture(PathBuf, comvs_core::scene::CaptureErrors),
    Options(OptionError),
    Pipeline(PipelineError),
    Refine(RefineError),
}

impl Failure {
    pub(crate) fn exit_code(&self) -> u8 {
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

pub(crate) fn open_capture(root: &Path, check: ImageCheck) -> Result<Capture, Failure> {
    Capture::open_with(root, check).map_err(|e| Failure::Capture(root.to_path_buf(), e))
}
