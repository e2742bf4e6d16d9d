//! Seeds of a refinement on the device: what [`PatchMatch::refine`](super::PatchMatch::refine)
//! uploads from host depth maps, and what mutual supervision makes where the Gaussians'
//! renders lie (`crate::mutual`), so both run the same kernels from the same buffers.

use comvs_core::data::DepthMap;
use comvs_core::options::PatchMatchOptions;

use super::{MvsError, MvsView};
use crate::gpu::{Gpu, GpuBuffer, GpuError};

/// One view's seed on the device, at the view's working size.
pub struct DeviceSeed {
    pub width: u32,
    pub height: u32,
    /// Per pixel the seeded plane (unit normal, depth), or (0, 0, 0, −1) where unseeded (the
    /// init kernel draws a random plane there).
    pub planes: GpuBuffer<[f32; 4]>,
    /// Per pixel the depth the other views' geometric term compares with: the seed's depth
    /// where its cost is ≤ `filter.max_cost`, else 0 (no support).
    pub source_depth: GpuBuffer<f32>,
}

impl DeviceSeed {
    /// Zeroed buffers for a `width` × `height` view (its maker fills them).
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        let n = (width * height) as usize;
        Ok(Self {
            width,
            height,
            planes: gpu.storage("seed planes", n)?,
            source_depth: gpu.storage("seed source depth", n)?,
        })
    }

    /// A checked host seed ([`PatchMatch::refine`](super::PatchMatch::refine)'s), uploaded.
    pub fn upload(gpu: &Gpu, seed: &DepthMap, max_cost: f32) -> Result<Self, GpuError> {
        Ok(Self {
            width: seed.width,
            height: seed.height,
            planes: gpu.upload("seed planes", &planes_of(seed))?,
            source_depth: gpu.upload("seed source depth", &source_depth_of(seed, max_cost))?,
        })
    }

    pub(super) fn check_size(&self, v: &MvsView) -> Result<(), MvsError> {
        let (w, h) = (v.geometry.width, v.geometry.height);
        let n = (w * h) as usize;
        if (self.width, self.height) != (w, h) || self.planes.len != n || self.source_depth.len != n
        {
            return Err(MvsError::Seed {
                view: v.name.clone(),
                message: format!(
                    "seed is {}x{} ({} planes), the view is {w}x{h}",
                    self.width, self.height, self.planes.len
                ),
            });
        }
        Ok(())
    }
}

/// `map`'s planes as the state holds them: (unit normal, depth), or (0, 0, 0, −1) unseeded.
pub(super) fn planes_of(map: &DepthMap) -> Vec<[f32; 4]> {
    map.depth
        .iter()
        .zip(&map.normal)
        .map(|(&d, n)| {
            if d > 0.0 {
                [n[0], n[1], n[2], d]
            } else {
                [0.0, 0.0, 0.0, -1.0]
            }
        })
        .collect()
}

/// `map`'s depths as another view's geometric term reads them: 0 where unreliable.
pub(super) fn source_depth_of(map: &DepthMap, max_cost: f32) -> Vec<f32> {
    map.depth
        .iter()
        .zip(&map.cost)
        .map(|(&d, &c)| if d > 0.0 && c <= max_cost { d } else { 0.0 })
        .collect()
}

/// The refinement's precondition on its seeds as a whole: with several seeded views, some
/// seeded pixel must be trusted (cost ≤ `filter.max_cost`), or the geometric term compares
/// against nothing and the refinement is photometric only. `seeded`: any pixel seeded;
/// `supporting`: any seeded pixel trusted; `views`: views with a seed.
pub fn check_support(
    seeded: bool,
    supporting: bool,
    views: usize,
    opts: &PatchMatchOptions,
) -> Result<(), MvsError> {
    if seeded && !supporting && views > 1 {
        return Err(MvsError::Seed {
            view: "(all)".into(),
            message: format!(
                "no seeded pixel has a cost <= filter.max_cost ({}), so no view supports \
                 another's geometric term; set the cost of the reliable seed pixels",
                opts.filter.max_cost
            ),
        });
    }
    Ok(())
}
