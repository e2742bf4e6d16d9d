//! Planar Gaussian splatting (ARCHITECTURE.md, "Planar Gaussians"): Gaussian state, the differentiable tile
//! rasterizer (GPU, forward and backward), its CPU f64 reference, and a plain Adam fit.

pub mod adam;
mod checkpoint;
pub mod densify;
mod device_state;
pub mod fit;
pub mod gaussians;
mod held_out;
pub mod init;
pub mod knn;
pub mod losses;
mod mutual;
pub mod optimizer;
pub mod reference;
pub mod render;
pub mod train;
pub mod train_metrics;
mod train_step;
mod train_views;
pub mod window;

pub use gaussians::{Gaussians, GpuGaussians};
pub use render::{Accumulation, Frame, Rasterizer, RenderOptions};
