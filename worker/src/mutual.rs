//! The two couplings between the Gaussians and PatchMatch (ARCHITECTURE.md, "Mutual
//! supervision"):
//!
//! - [`PatchMatchRefiner`]: the trainer's [`DepthRefiner`]. Each round turns the rendered
//!   depth + normal of the training views into PatchMatch seeds on the device, where the
//!   renders lie (`seed_from_render.wgsl`, CPU twin [`seed_from_render`]), refines them with
//!   seeded PatchMatch (photometric and geometric terms against the other views' seeds),
//!   filters the result with the MVS filter (cost, depth range, multi-view consistency,
//!   speckles) and keeps the pixels whose confidence exceeds `min_confidence`: L_pm's next
//!   target. The refined maps come back to the host (one read-back per view) for the filter.
//! - [`fuse_renders`]: the final surface's points. The trained Gaussians' depth + normal
//!   rendered for every view, checked across views by the same filter and fused with
//!   visibility by the same fusion as MVS.

use comvs_core::data::{DepthMap, PointCloud};
use comvs_core::options::{PatchMatchOptions, ViewSelectionOptions};
use comvs_core::scene::{Capture, ViewGeometry};

use bytemuck::{Pod, Zeroable};

use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};
use crate::mvs::filter::{FilterStats, filter_maps};
use crate::mvs::fusion::fuse;
use crate::mvs::patchmatch::{DeviceSeed, MvsError, MvsView, PatchMatch, check_support};
use crate::mvs::view_selection::select_source_views;
use crate::splat::gaussians::GpuGaussians;
use crate::splat::render::{OUT_STRIDE, Rasterizer, RenderOptions};
use crate::splat::train::{DepthRefiner, RefineError, Refined, RenderedGeometry};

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

/// Mirrors WGSL `SeedParams` (shaders/seed_from_render.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SeedParams {
    pub pixels: u32,
    /// The view's pair of counters (seeded, trusted).
    pub slot: u32,
    pub min_alpha: f32,
    pub max_cost: f32,
    pub depth_lo: f32,
    pub depth_hi: f32,
    pub _pad: [f32; 2],
}
const _: () = assert!(std::mem::size_of::<SeedParams>() == 32);

/// [`seed_from_render`] on the device: a frame's image (`OUT_STRIDE` floats per pixel) into a
/// [`DeviceSeed`], counting the seeded and trusted pixels into `counts[2 slot..2 slot + 2]`.
pub struct SeedKernel {
    kernel: Kernel,
}

impl SeedKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "seed_from_render.wgsl")?,
        })
    }

    /// Records the seed of a `seed.width` × `seed.height` render `image` with depth range
    /// `range`, trusted where its cost is ≤ `max_cost`.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        image: &GpuBuffer<f32>,
        seed: &DeviceSeed,
        (lo, hi): (f32, f32),
        max_cost: f32,
        counts: (&GpuBuffer<u32>, u32),
    ) -> Result<(), GpuError> {
        let pixels = seed.width * seed.height;
        assert!(
            image.len >= pixels as usize * OUT_STRIDE,
            "image smaller than the seed"
        );
        assert!(
            counts.0.len >= 2 * (counts.1 as usize + 1),
            "counts[{}] out of range",
            counts.1
        );
        let uniform = gpu.uniform(
            "seed params",
            &SeedParams {
                pixels,
                slot: counts.1,
                min_alpha: MIN_SEED_ALPHA,
                max_cost,
                depth_lo: lo,
                depth_hi: hi,
                _pad: [0.0; 2],
            },
        );
        self.kernel.record_linear(
            gpu,
            encoder,
            pixels,
            &[
                uniform.as_entire_binding(),
                image.binding(),
                seed.planes.binding(),
                seed.source_depth.binding(),
                counts.0.binding(),
            ],
        )
    }
}

/// Seeded PatchMatch over the training views at the training resolution.
pub struct PatchMatchRefiner<'g> {
    gpu: &'g Gpu,
    pm: PatchMatch<'g>,
    views: Vec<MvsView>,
    geometries: Vec<ViewGeometry>,
    opts: PatchMatchOptions,
    min_confidence: f32,
    seed_kernel: SeedKernel,
    /// Each view's seed buffers, made at its first seeding and reused by later rounds.
    seeds: Vec<Option<DeviceSeed>>,
    /// Views seeded this round.
    seeded: Vec<bool>,
    /// Per view: seeded and trusted pixels this round.
    counts: GpuBuffer<u32>,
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
        let n = views.len();
        Ok(Self {
            gpu,
            pm,
            geometries,
            opts,
            min_confidence,
            seed_kernel: SeedKernel::new(gpu)?,
            seeds: (0..n).map(|_| None).collect(),
            seeded: vec![false; n],
            counts: gpu.storage("seed counts", 2 * n.max(1))?,
            views,
        })
    }
}

impl DepthRefiner for PatchMatchRefiner<'_> {
    fn seed(&mut self, view: usize, image: &GpuBuffer<f32>) -> Result<(), RefineError> {
        let gpu = self.gpu;
        let v = self
            .views
            .get(view)
            .ok_or_else(|| format!("no view {view} to seed ({} views)", self.views.len()))?;
        let (w, h) = (v.geometry.width, v.geometry.height);
        if image.len != v.geometry.pixels() * OUT_STRIDE {
            return Err(format!(
                "the render of view {} holds {} floats, a {w}x{h} seed needs {}",
                v.name,
                image.len,
                v.geometry.pixels() * OUT_STRIDE
            )
            .into());
        }
        if self.seeds[view].is_none() {
            self.seeds[view] = Some(DeviceSeed::new(gpu, w, h)?);
        }
        let seed = self.seeds[view].as_ref().expect("made");
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        self.seed_kernel.record(
            gpu,
            &mut enc,
            image,
            seed,
            v.depth_range,
            self.opts.filter.max_cost,
            (&self.counts, view as u32),
        )?;
        gpu.queue.submit([enc.finish()]);
        self.seeded[view] = true;
        Ok(())
    }

    fn refine(&mut self) -> Result<Refined, RefineError> {
        let r = self.refine_maps()?;
        Ok(Refined {
            targets: r.maps.into_iter().map(|m| m.map(|m| m.depth)).collect(),
            pixels_seeded: r.pixels_seeded,
        })
    }
}

/// A round's refined maps, as [`PatchMatchRefiner::refine_maps`] gives them.
pub struct RefinedMaps {
    /// Depth, normal and cost of each seeded view (`None` for the others), pixels at or below
    /// the refiner's `min_confidence` invalidated, then filtered as MVS maps are.
    pub maps: Vec<Option<DepthMap>>,
    /// The filter's statistics per view.
    pub filter: Vec<FilterStats>,
    /// Pixels the renders seeded.
    pub pixels_seeded: usize,
}

impl PatchMatchRefiner<'_> {
    /// Refines this round's seeds into [`RefinedMaps`].
    pub fn refine_maps(&mut self) -> Result<RefinedMaps, RefineError> {
        let gpu = self.gpu;
        // Sync point: the seed counts (8 bytes a view).
        let counts = gpu.read_back(&self.counts)?;
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.counts.buffer, 0, None);
        gpu.queue.submit([enc.finish()]);
        let seeded_views = self.seeded.iter().filter(|&&s| s).count();
        let (mut seeded, mut trusted) = (0usize, 0usize);
        for (i, _) in self.seeded.iter().enumerate().filter(|(_, s)| **s) {
            seeded += counts[2 * i] as usize;
            trusted += counts[2 * i + 1] as usize;
        }
        check_support(seeded > 0, trusted > 0, seeded_views, &self.opts)?;
        // This round's seeds; views not seeded stay out (not refined, supporting nothing).
        let round: Vec<Option<DeviceSeed>> = self
            .seeds
            .iter_mut()
            .zip(&self.seeded)
            .map(|(s, &on)| if on { s.take() } else { None })
            .collect();
        let result = self
            .pm
            .refine_seeded(&self.views, &round, &self.opts, &mut |_, _, _| {});
        for (slot, seed) in self.seeds.iter_mut().zip(round) {
            if seed.is_some() {
                *slot = seed;
            }
        }
        self.seeded.iter_mut().for_each(|s| *s = false);
        let mut refined = result?;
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
        let stats = filter_maps(
            &mut refined,
            &self.geometries,
            &sources,
            &masks,
            &ranges,
            &self.opts.filter,
        );
        Ok(RefinedMaps {
            maps: refined,
            filter: stats,
            pixels_seeded: seeded,
        })
    }
}

/// How [`fuse_renders`] chooses the pixels it fuses.
#[derive(Debug, Clone, Copy)]
pub struct RenderFusionOptions<'a> {
    /// Refine the renders with one seeded PatchMatch round first and keep the pixels above
    /// this confidence; `None` fuses the renders as they are.
    pub patchmatch: Option<f32>,
    /// The capture's masks bound the fused pixels, as in MVS; without, every pixel the
    /// filter passes is fused.
    pub masks: bool,
    /// Per view (at the fusion size), pixels another source already has a point for (the
    /// MVS stage's depth maps): they pass the filter as usual, then stay out of the fusion,
    /// so the renders only fill where that source has nothing.
    pub covered: Option<&'a [Vec<bool>]>,
}

impl Default for RenderFusionOptions<'_> {
    fn default() -> Self {
        Self {
            patchmatch: None,
            masks: true,
            covered: None,
        }
    }
}

/// Invalidates the `covered` pixels of `maps` (views without a coverage keep theirs);
/// returns how many were valid.
fn drop_covered(maps: &mut [Option<DepthMap>], covered: Option<&[Vec<bool>]>) -> usize {
    let Some(covered) = covered else { return 0 };
    let mut dropped = 0;
    for (m, c) in maps.iter_mut().zip(covered) {
        let Some(m) = m else { continue };
        if c.len() != m.len() {
            continue;
        }
        for (p, &is_covered) in c.iter().enumerate() {
            if is_covered && m.is_valid(p) {
                m.invalidate(p);
                dropped += 1;
            }
        }
    }
    dropped
}

/// What [`fuse_renders`] made.
pub struct RenderFusion {
    pub maps: Vec<Option<DepthMap>>,
    pub cloud: PointCloud,
    pub filter: Vec<FilterStats>,
    pub geometries: Vec<ViewGeometry>,
    /// Pixels that passed the filter but were left out as `covered`.
    pub left_to_others: usize,
}

/// Renders depth + normal of `gaussians` for every view of `capture` at `opts.max_size`,
/// filters the maps across views and fuses them into points with visibility (coloured from
/// the images, as MVS fusion).
///
/// With `patchmatch = Some(min_confidence)` the renders are first refined by one seeded
/// PatchMatch round, as a mutual-supervision round refines them, and the refined pixels with
/// confidence above `min_confidence` are fused instead. Rendered maps of one model always
/// agree with each other, so the multi-view filter cannot catch where the model is wrong;
/// the round's photometric cost can. See [`RenderFusionOptions`] for the masks and for
/// leaving pixels to another source of points.
pub fn fuse_renders(
    gpu: &Gpu,
    capture: &Capture,
    gaussians: &GpuGaussians,
    opts: &PatchMatchOptions,
    fusion: &RenderFusionOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderFusion, MvsError> {
    let RenderFusionOptions {
        patchmatch,
        masks,
        covered,
    } = *fusion;
    let rasterizer = Rasterizer::new(gpu)?;
    let geometries = capture.views(opts.max_size);
    let render = RenderOptions {
        sh_degree: gaussians.sh_degree,
        ..Default::default()
    };
    if let Some(min_confidence) = patchmatch {
        // The refiner loads the views (images, masks, sources, depth ranges) itself.
        let mut refiner =
            PatchMatchRefiner::new(gpu, capture, opts.max_size, opts, min_confidence)?;
        if !masks {
            // Masks act in the filter only (PatchMatch runs on every pixel).
            refiner.views.iter_mut().for_each(|v| v.mask = None);
        }
        for (i, g) in geometries.iter().enumerate() {
            progress(i, geometries.len());
            let frame = rasterizer.forward(gpu, gaussians, g, &render)?;
            refiner.seed(i, &frame.image).map_err(refine_error)?;
        }
        progress(geometries.len(), geometries.len());
        let mut refined = refiner.refine_maps().map_err(refine_error)?;
        let left_to_others = drop_covered(&mut refined.maps, covered);
        let rgb: Vec<&[u8]> = refiner.views.iter().map(|v| &v.rgb[..]).collect();
        let sources: Vec<Vec<usize>> = refiner.views.iter().map(|v| v.sources.clone()).collect();
        let cloud = fuse(&refined.maps, &geometries, &rgb, &sources, &opts.fusion);
        return Ok(RenderFusion {
            maps: refined.maps,
            cloud,
            filter: refined.filter,
            geometries,
            left_to_others,
        });
    }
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
    let mut maps = Vec::with_capacity(geometries.len());
    let mut rgb = Vec::with_capacity(geometries.len());
    let mut view_masks = Vec::with_capacity(geometries.len());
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
        view_masks.push(view.mask.filter(|_| masks));
    }
    progress(geometries.len(), geometries.len());
    let filter = filter_maps(
        &mut maps,
        &geometries,
        &sources,
        &view_masks,
        &ranges,
        &opts.filter,
    );
    let left_to_others = drop_covered(&mut maps, covered);
    let rgb_refs: Vec<&[u8]> = rgb.iter().map(|c| &c[..]).collect();
    let cloud = fuse(&maps, &geometries, &rgb_refs, &sources, &opts.fusion);
    Ok(RenderFusion {
        maps,
        cloud,
        filter,
        geometries,
        left_to_others,
    })
}

/// A refinement failure of the final fusion as an MVS error.
fn refine_error(e: RefineError) -> MvsError {
    match e.downcast::<MvsError>() {
        Ok(e) => *e,
        Err(other) => MvsError::Seed {
            view: "(final fusion)".into(),
            message: other.to_string(),
        },
    }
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
