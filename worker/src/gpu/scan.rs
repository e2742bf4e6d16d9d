//! Exclusive prefix sum of `u32` on the GPU (`scan_blocks.wgsl`, `scan_add.wgsl`): blocks of
//! 256 are scanned in workgroup memory, their totals scanned recursively, then added back. On
//! a CPU device with one subgroup size one subgroup scans each block by broadcasts instead
//! (`scan_blocks_subgroup.wgsl`, [`lanes`](super::lanes)).

use bytemuck::{Pod, Zeroable};

use super::kernel::{Kernel, WORKGROUP};
use super::{Gpu, GpuBuffer, GpuError, lanes};

/// Mirrors WGSL `ScanParams` (shaders/scan_blocks.wgsl, scan_add.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ScanParams {
    pub n: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

impl ScanParams {
    pub fn new(n: u32) -> Self {
        Self {
            n,
            ..Zeroable::zeroed()
        }
    }
}
const _: () = assert!(std::mem::size_of::<ScanParams>() == 16);

pub struct Scan {
    blocks: Kernel,
    /// `blocks` runs one subgroup-sized workgroup per block (the subgroup kernel), not one
    /// invocation per value.
    blocks_per_block: bool,
    add: Kernel,
}

/// The uniforms and block-sum buffers of every level for one length, reusable across calls.
pub struct ScanPlan {
    n: u32,
    levels: Vec<(wgpu::Buffer, GpuBuffer<u32>, u32)>,
}

impl Scan {
    /// The scan with the device's block kernel ([`lanes::broadcast_lanes`]).
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Self::with_subgroup_blocks(gpu, lanes::broadcast_lanes(gpu))
    }

    /// The scan whose blocks are scanned by subgroups of `lanes` lanes, or in workgroup
    /// memory (`None`). Both give the same sums (tests/splat_sort.rs).
    pub fn with_subgroup_blocks(gpu: &Gpu, lanes: Option<u32>) -> Result<Self, GpuError> {
        let blocks = match lanes {
            Some(lanes) => Kernel::from_source(
                gpu,
                "scan_blocks_subgroup.wgsl",
                &lanes::compose("scan_blocks_subgroup.wgsl", lanes)?,
            )?
            .expect_workgroup(lanes)?,
            None => Kernel::new(gpu, "scan_blocks.wgsl")?.expect_workgroup(WORKGROUP)?,
        };
        Ok(Self {
            blocks,
            blocks_per_block: lanes.is_some(),
            add: Kernel::new(gpu, "scan_add.wgsl")?.expect_workgroup(WORKGROUP)?,
        })
    }

    pub fn plan(&self, gpu: &Gpu, n: u32) -> Result<ScanPlan, GpuError> {
        let mut levels = Vec::new();
        let mut len = n;
        while len > 0 {
            let blocks = len.div_ceil(WORKGROUP);
            let uniform = gpu.uniform("scan params", &ScanParams::new(len));
            levels.push((
                uniform,
                gpu.storage("scan block sums", blocks as usize)?,
                len,
            ));
            if blocks == 1 {
                break;
            }
            len = blocks;
        }
        Ok(ScanPlan { n, levels })
    }

    /// Records the in-place exclusive scan of the first `plan.n` values of `values`.
    pub fn record(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        plan: &ScanPlan,
        values: &GpuBuffer<u32>,
    ) -> Result<(), GpuError> {
        debug_assert!(values.len >= plan.n as usize);
        self.record_level(gpu, encoder, plan, 0, values)
    }

    fn record_level(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        plan: &ScanPlan,
        level: usize,
        values: &GpuBuffer<u32>,
    ) -> Result<(), GpuError> {
        let Some((uniform, sums, len)) = plan.levels.get(level) else {
            return Ok(());
        };
        let blocks = [
            uniform.as_entire_binding(),
            values.binding(),
            sums.binding(),
        ];
        if self.blocks_per_block {
            self.blocks
                .record_workgroups(gpu, encoder, len.div_ceil(WORKGROUP), &blocks)?;
        } else {
            self.blocks.record_linear(gpu, encoder, *len, &blocks)?;
        }
        if sums.len > 1 {
            self.record_level(gpu, encoder, plan, level + 1, sums)?;
            self.add.record_linear(
                gpu,
                encoder,
                *len,
                &[
                    uniform.as_entire_binding(),
                    values.binding(),
                    sums.binding(),
                ],
            )?;
        }
        Ok(())
    }
}

/// CPU twin: exclusive prefix sum (wrapping, as the GPU's u32 adds).
pub fn exclusive_scan_cpu(values: &[u32]) -> Vec<u32> {
    let mut acc = 0u32;
    values
        .iter()
        .map(|&v| {
            let out = acc;
            acc = acc.wrapping_add(v);
            out
        })
        .collect()
}
