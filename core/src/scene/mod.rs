//! Capture input: COLMAP (text and binary) and nerfstudio models, validation, image loading.
//!
//! Data flow: [`Capture::open`] finds and reads the model, checks it and every image file,
//! and returns a [`Capture`] or every [`CaptureProblem`] found. [`Capture::load_view`] then
//! gives undistorted, resized pixels for one view.

pub mod camera;
pub mod capture;
pub mod colmap_binary;
pub mod colmap_text;
pub mod load;
pub mod model;
pub mod nerfstudio;
pub mod problem;
pub mod resample;
mod validate;
pub use validate::ImageCheck;

pub use camera::{Camera, CameraModel, Distortion, Intrinsics, fit_size};
pub use capture::{
    Capture, CaptureImage, DEFAULT_MAX_SIZE, SceneBounds, SparsePoint, ViewGeometry,
};
pub use load::{LoadError, ViewImage};
pub use model::{ModelFormat, SparseModel};
pub use problem::{CaptureErrors, CaptureProblem, Location, ProblemReport};
