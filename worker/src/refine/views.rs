//! The refinement's views: the capture's images at each scale, and the pairs (each view with
//! its best source views from the view selection) whose photo-consistency it sums.

use comvs_core::options::ViewSelectionOptions;
use comvs_core::scene::{Capture, ViewGeometry};

use super::run::RefineError;
use crate::mvs::pyramid::{cpu, half_size};

/// One view: its camera at the finest scale and its grey pyramid (finest first).
#[derive(Debug, Clone)]
pub struct RefineView {
    pub geometry: ViewGeometry,
    pub levels: Vec<Vec<f32>>,
    /// The finest level in colour (RGB8, row-major) for the vertex colours; empty: the view
    /// gives no colour.
    pub rgb: Vec<u8>,
}

/// The camera of `g` at scale `s`: the pyramid's sizes, intrinsics halved `s` times (the
/// pyramid's filter keeps pixel centres aligned, see `mvs::pyramid`).
pub fn at_scale(g: &ViewGeometry, s: usize) -> ViewGeometry {
    let (mut w, mut h) = (g.width, g.height);
    for _ in 0..s {
        (w, h) = half_size(w, h);
    }
    let f = 0.5f64.powi(s as i32);
    let mut k = g.intrinsics;
    k.fx *= f;
    k.fy *= f;
    k.cx *= f;
    k.cy *= f;
    ViewGeometry {
        width: w,
        height: h,
        intrinsics: k,
        pose: g.pose,
    }
}

/// Every image of the capture at `max_size`, as grey pyramids of `scales` levels.
pub fn load_views(
    capture: &Capture,
    max_size: u32,
    scales: usize,
) -> Result<Vec<RefineView>, RefineError> {
    (0..capture.images.len())
        .map(|i| {
            let v = capture.load_view(i, max_size)?;
            let size = (v.geometry.width, v.geometry.height);
            Ok(RefineView {
                geometry: v.geometry,
                levels: cpu::pyramid(&v.rgb, size, scales),
                rgb: v.rgb,
            })
        })
        .collect()
}

/// (reference, source) pairs: each view with its `per_view` best source views.
pub fn view_pairs(
    capture: &Capture,
    views: &[ViewGeometry],
    per_view: usize,
) -> Vec<(usize, usize)> {
    let selection = crate::mvs::view_selection::select_source_views(
        capture,
        views,
        &ViewSelectionOptions::default(),
    );
    let mut pairs = Vec::new();
    for (i, sources) in selection.sources.iter().enumerate() {
        for s in sources.iter().take(per_view) {
            pairs.push((i, s.index));
        }
    }
    pairs
}
