//! The two couplings between the Gaussians and PatchMatch (ARCHITECTURE.md, "Mutual
//! supervision"):
//!
//! - [`PatchMatchRefiner`]: the trainer's [`DepthRefiner`]. Each round turns the rendered
//!   depth + normal of the training views into PatchMatch seeds, refines them with seeded
//!   PatchMatch (photometric and geometric terms against the other views' seeds), filters the
//!   result with the MVS filter (cost, depth range, multi-view consistency, speckles) and keeps
//!   the pixels whose confidence exceeds `min_confidence`: L_pm's next target.
//! - [`fuse_renders`]: the final surface's points. The trained Gaussians' depth + normal
//!   rendered for every view, checked across views by the same filter and fused with
//!   visibility by the same fusion as MVS.

use comvs_core::data::{DepthMap, PointCloud};
use comvs_core::options::{PatchMatchOptions, ViewSelectionOptions};
use comvs_core::scene::{Capture, ViewGeometry};

use crate::gpu::Gpu;
use crate::mvs::filter::{FilterStats, filter_maps};
use crate::mvs::fusion::fuse;
use crate::mvs::patchmatch::{MvsError, MvsView, PatchMatch};
use crate::mvs::view_selection::select_source_views;
use crate::splat::gaussians::GpuGaussians;
use crate::splat::render::{Rasterizer, RenderOptions};
use crate::splat::train::{DepthRefiner, RenderedGeometry};

/// Rendered pixels with at least this opacity seed PatchMatch (and make fused points).
pub const MIN_SEED_ALPHA: f32 = 0.5;

/// A seed from a render: depth where the opacity reaches [`MIN_SEED_ALPHA`] inside the depth
/// range, the normal made unit length, the cost 1 − alpha (how far the seed is trusted).
pub fn seed_from_render(
    (width, height): (u32, u32),
    render: &RenderedGeometry,
    (lo, hi): (f32, f32),
) -> DepthMap {
    let mut m = DepthMap::empty(width, height);
    for p in 0..m.len() {
        let d = render.depth[p];
        let a = render.alpha[p];
        if !(a >= MIN_SEED_ALPHA && d >= lo && d <= hi) {
            continue;
        }
        let n = render.normal[p];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if !(len.is_finite() && len > 1e-6) {
            continue;
        }
        m.depth[p] = d;
        m.normal[p] = n.map(|c| c / len);
        m.cost[p] = (1.0 - a).clamp(0.0, 1.0);
    }
    m
}

/// Seeded PatchMatch over the training views at the training resolution.
pub struct PatchMatchRefiner<'g> {
    pm: PatchMatch<'g>,
    views: Vec<MvsView>,
    geometries: Vec<ViewGeometry>,
    opts: PatchMatchOptions,
    min_confidence: f32,
}

impl<'g> PatchMatchRefiner<'g> {
    /// Loads the views at `max_size` (the training size) with their source views and depth
    /// ranges; `opts` are the MVS options (their `max_size` is replaced).
    pub fn new(
        gpu: &'g Gpu,
        capture: &Capture,
        max_size: u32,
        opts: &PatchMatchOptions,
        min_confidence: f32,
    ) -> Result<Self, MvsError> {
        let opts = PatchMatchOptions {
            max_size,
            ..opts.clone()
        };
        let geometries = capture.views(max_size);
        let selection = select_source_views(
            capture,
            &geometries,
            &ViewSelectionOptions {
                max_source_views: opts.max_source_views,
                ..Default::default()
            },
        );
        let pm = PatchMatch::new(gpu)?;
        let views = pm.prepare(capture, &selection, &opts, &mut |_, _, _| {})?;
        Ok(Self {
            pm,
            views,
            geometries,
            opts,
            min_confidence,
        })
    }
}

impl DepthRefiner for PatchMatchRefiner<'_> {
    fn refine(
        &mut self,
        renders: &[Option<RenderedGeometry>],
    ) -> Result<Vec<Option<Vec<f32>>>, Box<dyn std::error::Error + Send + Sync>> {
        let seeds: Vec<Option<DepthMap>> = self
            .views
            .iter()
            .zip(renders)
            .map(|(v, r)| {
                r.as_ref().map(|r| {
                    let size = (v.geometry.width, v.geometry.height);
                    seed_from_render(size, r, v.depth_range)
                })
            })
            .collect();
        let mut refined = self
            .pm
            .refine(&self.views, &seeds, &self.opts, &mut |_, _, _| {})?;
        for (m, v) in refined.iter_mut().zip(&self.views) {
            let Some(m) = m else { continue };
            let conf = m.confidence();
            for (p, c) in conf.iter().enumerate() {
                if *c <= self.min_confidence {
                    m.invalidate(p);
                }
            }
            debug_assert_eq!(m.len(), v.geometry.pixels());
        }
        let sources: Vec<Vec<usize>> = self.views.iter().map(|v| v.sources.clone()).collect();
        let masks: Vec<Option<Vec<u8>>> = self.views.iter().map(|v| v.mask.clone()).collect();
        let ranges: Vec<(f32, f32)> = self.views.iter().map(|v| v.depth_range).collect();
        filter_maps(
            &mut refined,
            &self.geometries,
            &sources,
            &masks,
            &ranges,
            &self.opts.filter,
        );
        Ok(refined.into_iter().map(|m| m.map(|m| m.depth)).collect())
    }
}

/// What [`fuse_renders`] made.
pub struct RenderFusion {
    pub maps: Vec<Option<DepthMap>>,
    pub cloud: PointCloud,
    pub filter: Vec<FilterStats>,
    pub geometries: Vec<ViewGeometry>,
}

/// Renders depth + normal of `gaussians` for every view of `capture` at `opts.max_size`,
/// filters the maps across views and fuses them into points with visibility (coloured from
/// the images, as MVS fusion).
pub fn fuse_renders(
    gpu: &Gpu,
    capture: &Capture,
    gaussians: &GpuGaussians,
    opts: &PatchMatchOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderFusion, MvsError> {
    let rasterizer = Rasterizer::new(gpu)?;
    let geometries = capture.views(opts.max_size);
    let selection = select_source_views(
        capture,
        &geometries,
        &ViewSelectionOptions {
            max_source_views: opts.max_source_views,
            ..Default::default()
        },
    );
    let sources: Vec<Vec<usize>> = selection
        .sources
        .iter()
        .map(|s| s.iter().map(|v| v.index).collect())
        .collect();
    let ranges =
        crate::mvs::patchmatch::depth_ranges(capture, &geometries, opts.depth_margin as f64);
    let render = RenderOptions {
        sh_degree: gaussians.sh_degree,
        ..Default::default()
    };
    let mut maps = Vec::with_capacity(geometries.len());
    let mut rgb = Vec::with_capacity(geometries.len());
    let mut masks = Vec::with_capacity(geometries.len());
    for (i, g) in geometries.iter().enumerate() {
        progress(i, geometries.len());
        let view = capture.load_view(i, opts.max_size)?;
        let frame = rasterizer.forward(gpu, gaussians, g, &render)?;
        let rendered = RenderedGeometry::from_frame(&gpu.read_back(&frame.image)?);
        maps.push(Some(seed_from_render(
            (g.width, g.height),
            &rendered,
            ranges[i],
        )));
        rgb.push(view.rgb);
        masks.push(view.mask);
    }
    progress(geometries.len(), geometries.len());
    let filter = filter_maps(
        &mut maps,
        &geometries,
        &sources,
        &masks,
        &ranges,
        &opts.filter,
    );
    let rgb_refs: Vec<&[u8]> = rgb.iter().map(|c| &c[..]).collect();
    let cloud = fuse(&maps, &geometries, &rgb_refs, &sources, &opts.fusion);
    Ok(RenderFusion {
        maps,
        cloud,
        filter,
        geometries,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_from_renders_keep_opaque_in_range_pixels_with_unit_normals() {
        // Pixels: opaque and fine; too transparent; out of range; zero normal; NaN depth.
        let depth = [2.0, 2.0, 9.0, 2.0, f32::NAN];
        let normal = [
            [0.0, 0.0, -0.5],
            [0.0, 0.0, -1.0],
            [0.0, 0.0, -1.0],
            [0.0; 3],
            [0.0, 0.0, -1.0],
        ];
        let alpha = [0.8, 0.3, 0.9, 0.9, 0.9];
        let render = RenderedGeometry {
            depth: depth.into(),
            normal: normal.into(),
            alpha: alpha.into(),
        };
        let m = seed_from_render((5, 1), &render, (1.0, 4.0));
        assert_eq!(m.depth, [2.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            m.normal[0],
            [0.0, 0.0, -1.0],
            "alpha-blended normal made unit"
        );
        assert!((m.cost[0] - 0.2).abs() < 1e-6, "cost 1 - alpha");
        assert!(
            m.cost[1..].iter().all(|&c| c > 1.0),
            "unseeded pixels support nothing"
        );
    }
}
