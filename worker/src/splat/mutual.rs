//! The interface between the trainer and PatchMatch in mutual supervision: a round is seeded
//! with each training view's render, on the device where it lies, and gives back L_pm's
//! targets ([`DepthRefiner`]); and the rendered geometry read back to the host
//! ([`RenderedGeometry`], what the final fusion filters and fuses).

use super::render::{OUT_STRIDE, channel};
use crate::gpu::GpuBuffer;

/// A refiner's error, whatever its half of the work.
pub type RefineError = Box<dyn std::error::Error + Send + Sync>;

/// The rendered geometry of one view read back to the host, at the render's resolution:
/// camera-space depth D/(−N·r) (0 where nothing was rendered), the alpha-blended normal (not
/// unit length) and the alpha.
pub struct RenderedGeometry {
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    pub alpha: Vec<f32>,
}

impl RenderedGeometry {
    /// From a frame's image read back (`OUT_STRIDE` floats per pixel).
    pub fn from_frame(image: &[f32]) -> Self {
        let px = image.len() / OUT_STRIDE;
        let at = |p: usize, c: usize| image[p * OUT_STRIDE + c];
        Self {
            depth: (0..px)
                .map(|p| {
                    let d = at(p, channel::DEPTH);
                    if d.is_finite() && d > 0.0 { d } else { 0.0 }
                })
                .collect(),
            normal: (0..px)
                .map(|p| std::array::from_fn(|c| at(p, channel::NORMAL + c)))
                .collect(),
            alpha: (0..px).map(|p| at(p, channel::ALPHA)).collect(),
        }
    }
}

/// The PatchMatch half of mutual supervision, called by [`super::train::train`] at each
/// refinement round (`TrainOptions::refine_round_after`): every training view is seeded, then
/// the round refines them.
pub trait DepthRefiner {
    /// Seeds view `view` (the trainer's view index) for this round with its render: `image`,
    /// `OUT_STRIDE` floats per pixel at the training size, read on the device.
    fn seed(&mut self, view: usize, image: &GpuBuffer<f32>) -> Result<(), RefineError>;

    /// Refines the views seeded since the last round.
    fn refine(&mut self) -> Result<Refined, RefineError>;
}

/// What a round gives back.
pub struct Refined {
    /// L_pm's next target depth per view (index-aligned with the trainer's views; 0 where it
    /// has no depth, `None` for a view that was not seeded).
    pub targets: Vec<Option<Vec<f32>>>,
    /// Pixels the renders seeded (opaque enough, in range, with a normal).
    pub pixels_seeded: usize,
}
