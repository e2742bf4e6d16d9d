//! Intersection capacities per view, so that a training loop renders without reading the
//! intersection count back every time ([`Rasterizer::forward_bounded`]).
//!
//! A view's first render is exact (one read-back) and sets its capacity to the count plus
//! slack. Later renders are bounded by it and record on the device the largest count each
//! view needed. [`ViewCapacities::sync`] reads those counts at a sync point the caller already
//! has (the trainer's loss read-back every `log_every` iterations, its densification steps),
//! grows the views that ran short and counts them, so a render may be short of slots only
//! between two syncs, and then renders its nearest Gaussians exactly.

use comvs_core::scene::ViewGeometry;

use super::{Frame, Rasterizer, RenderOptions};
use crate::gpu::{Gpu, GpuBuffer, GpuError};
use crate::splat::gaussians::GpuGaussians;

/// A count plus a half and 1,024 slots: room for the Gaussians to move and grow between
/// two syncs (at the fast preset's scale rate, 5e-3 a step in log scale, a Gaussian's
/// footprint can grow by e^0.3 ≈ 1.35 in 30 iterations; a quarter ran short).
fn with_slack(count: u32) -> u32 {
    count.saturating_add(count / 2).saturating_add(1024)
}

pub struct ViewCapacities {
    /// Slots per view; 0 = not measured yet (its next render is exact).
    capacity: Vec<u32>,
    /// Device: the largest count each view's renders needed since the last sync.
    needed: GpuBuffer<u32>,
    /// Views found at a sync to have needed more slots than they had (each such view had at
    /// least one render that dropped its farthest intersections).
    pub overflows: u64,
    /// Exact renders (one read-back each).
    pub exact_renders: u64,
}

impl ViewCapacities {
    pub fn new(gpu: &Gpu, views: usize) -> Result<Self, GpuError> {
        Ok(Self {
            capacity: vec![0; views],
            needed: gpu.storage("splat intersections needed", views.max(1))?,
            overflows: 0,
            exact_renders: 0,
        })
    }

    /// Slots allotted to `view` (0 before its first render).
    pub fn capacity(&self, view: usize) -> u32 {
        self.capacity[view]
    }

    /// Renders view `view` (index into the views this was made for): exact the first time,
    /// bounded by its capacity after that.
    pub fn forward(
        &mut self,
        rasterizer: &Rasterizer,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        view: usize,
        camera: &ViewGeometry,
        options: &RenderOptions,
    ) -> Result<Frame, GpuError> {
        match self.capacity[view] {
            0 => {
                let frame = rasterizer.forward(gpu, gaussians, camera, options)?;
                self.capacity[view] = with_slack(frame.intersection_slots);
                self.exact_renders += 1;
                Ok(frame)
            }
            c => rasterizer.forward_bounded(
                gpu,
                gaussians,
                camera,
                options,
                c,
                &self.needed,
                view as u32,
            ),
        }
    }

    /// Sync point (one read-back of 4 bytes per view): reads what the renders since the last
    /// sync needed, grows the views that ran short, shrinks those that hold more than twice
    /// what they need, and returns how many ran short.
    pub fn sync(&mut self, gpu: &Gpu) -> Result<u32, GpuError> {
        let needed = gpu.read_back(&self.needed)?;
        let mut short = 0;
        for (cap, &need) in self.capacity.iter_mut().zip(&needed) {
            if *cap == 0 {
                continue;
            }
            if need > *cap {
                short += 1;
                *cap = with_slack(need);
            } else if need > 0 && with_slack(need) < *cap / 2 {
                *cap = with_slack(need);
            }
        }
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.needed.buffer, 0, None);
        gpu.queue.submit([enc.finish()]);
        self.overflows += short as u64;
        Ok(short)
    }

    /// After a densification changed the number of Gaussians from `before` to `after`: the
    /// counts grow with the Gaussians, so every capacity grows by their ratio (a shrink waits
    /// for the next sync to show it).
    pub fn rescale(&mut self, before: usize, after: usize) {
        if after <= before || before == 0 {
            return;
        }
        let ratio = after as f64 / before as f64;
        for cap in self.capacity.iter_mut().filter(|c| **c > 0) {
            *cap = ((*cap as f64 * ratio).ceil() as u64).min(u32::MAX as u64) as u32;
        }
    }
}
