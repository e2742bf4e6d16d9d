//! The interface between the trainer and PatchMatch in mutual supervision: what a round is
//! seeded with (the rendered geometry) and what gives back L_pm's targets ([`DepthRefiner`]).

use super::render::{OUT_STRIDE, channel};

/// The rendered geometry of one training view that a PatchMatch round is seeded with, at the
/// training resolution: camera-space depth D/(−N·r) (0 where nothing was rendered), the
/// alpha-blended normal (not unit length) and the alpha.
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

/// The PatchMatch half of mutual supervision, called by [`super::train::train`] at each refinement round
/// (`TrainOptions::refine_round_after`).
pub trait DepthRefiner {
    /// L_pm's next target depth per view (index-aligned with `renders`, which has `None` for
    /// held-out views; a target is 0 where it has no depth, `None` for no target at all).
    fn refine(
        &mut self,
        renders: &[Option<RenderedGeometry>],
    ) -> Result<Vec<Option<Vec<f32>>>, Box<dyn std::error::Error + Send + Sync>>;
}
