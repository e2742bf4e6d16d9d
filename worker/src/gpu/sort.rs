//! Stable LSD radix sort of (u32 key, u32 value) pairs on the GPU, 4 bits per pass
//! (`sort_radix_histogram.wgsl`, the scan, `sort_radix_scatter.wgsl`). Only the low `bits` of
//! the keys are sorted, so the tile-id pass costs ceil(log2(tiles) / 4) passes, not 8. On a
//! CPU device with one subgroup size the histogram counts and the scatter ranks by subgroup
//! broadcasts (`sort_radix_histogram_subgroup.wgsl`, `sort_radix_scatter_subgroup.wgsl`;
//! [`lanes`](super::lanes)).

use bytemuck::{Pod, Zeroable};

use super::kernel::{Kernel, WORKGROUP};
use super::scan::Scan;
use super::{Gpu, GpuBuffer, GpuError, lanes};

/// Mirrors WGSL `RadixParams` (shaders/common/radix.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RadixParams {
    pub n: u32,
    pub shift: u32,
    pub n_blocks: u32,
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<RadixParams>() == 16);

const DIGITS: u32 = 16;

pub struct RadixSort {
    histogram: Kernel,
    /// The histogram and the scatter run one subgroup-sized workgroup per block (the
    /// subgroup kernels), not one invocation per key.
    per_block: bool,
    scatter: Kernel,
}

impl RadixSort {
    /// The sort with the device's kernels ([`lanes::broadcast_lanes`]).
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Self::with_subgroup_kernels(gpu, lanes::broadcast_lanes(gpu))
    }

    /// The sort whose histogram and scatter work by broadcasts in subgroups of `lanes`
    /// lanes, or the workgroup kernels (`None`). Both sort the same (tests/splat_sort.rs).
    pub fn with_subgroup_kernels(gpu: &Gpu, lanes: Option<u32>) -> Result<Self, GpuError> {
        Ok(match lanes {
            Some(lanes) => Self {
                histogram: Kernel::from_source(
                    gpu,
                    "sort_radix_histogram_subgroup.wgsl",
                    &lanes::compose("sort_radix_histogram_subgroup.wgsl", lanes)?,
                )?
                .expect_workgroup(lanes)?,
                per_block: true,
                scatter: Kernel::from_source(
                    gpu,
                    "sort_radix_scatter_subgroup.wgsl",
                    &lanes::compose("sort_radix_scatter_subgroup.wgsl", lanes)?,
                )?
                .expect_workgroup(lanes)?,
            },
            None => Self {
                histogram: Kernel::new(gpu, "sort_radix_histogram.wgsl")?
                    .expect_workgroup(WORKGROUP)?,
                per_block: false,
                scatter: Kernel::new(gpu, "sort_radix_scatter.wgsl")?
                    .expect_workgroup(WORKGROUP)?,
            },
        })
    }

    /// Records a stable sort of the first `n` pairs by the low `bits` of the keys; the result
    /// ends in `keys`/`values` (`tmp_keys`/`tmp_values` are scratch of at least `n`).
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        gpu: &Gpu,
        scan: &Scan,
        encoder: &mut wgpu::CommandEncoder,
        n: u32,
        bits: u32,
        keys: &GpuBuffer<u32>,
        values: &GpuBuffer<u32>,
        tmp_keys: &GpuBuffer<u32>,
        tmp_values: &GpuBuffer<u32>,
    ) -> Result<(), GpuError> {
        if n <= 1 || bits == 0 {
            return Ok(());
        }
        let n_blocks = n.div_ceil(WORKGROUP);
        let hist = gpu.storage::<u32>("radix histogram", (DIGITS * n_blocks) as usize)?;
        let plan = scan.plan(gpu, DIGITS * n_blocks)?;
        let passes = bits.min(32).div_ceil(4);
        let mut src = (keys, values);
        let mut dst = (tmp_keys, tmp_values);
        for pass in 0..passes {
            let uniform = gpu.uniform(
                "radix params",
                &RadixParams {
                    n,
                    shift: 4 * pass,
                    n_blocks,
                    _pad: 0,
                },
            );
            let histogram = [uniform.as_entire_binding(), src.0.binding(), hist.binding()];
            let scatter = [
                uniform.as_entire_binding(),
                src.0.binding(),
                src.1.binding(),
                hist.binding(),
                dst.0.binding(),
                dst.1.binding(),
            ];
            if self.per_block {
                self.histogram
                    .record_workgroups(gpu, encoder, n_blocks, &histogram)?;
                scan.record(gpu, encoder, &plan, &hist)?;
                self.scatter
                    .record_workgroups(gpu, encoder, n_blocks, &scatter)?;
            } else {
                self.histogram.record_linear(gpu, encoder, n, &histogram)?;
                scan.record(gpu, encoder, &plan, &hist)?;
                self.scatter.record_linear(gpu, encoder, n, &scatter)?;
            }
            std::mem::swap(&mut src, &mut dst);
        }
        if passes % 2 == 1 {
            let bytes = n as u64 * 4;
            encoder.copy_buffer_to_buffer(&tmp_keys.buffer, 0, &keys.buffer, 0, bytes);
            encoder.copy_buffer_to_buffer(&tmp_values.buffer, 0, &values.buffer, 0, bytes);
        }
        Ok(())
    }
}

/// Bits needed to represent keys `0..count`.
pub fn key_bits(count: u32) -> u32 {
    32 - count.saturating_sub(1).leading_zeros()
}

/// CPU twin: stable sort of the pairs by the low `bits` of the keys, rounded up to whole 4-bit
/// digits as the GPU passes do.
pub fn sort_pairs_cpu(keys: &[u32], values: &[u32], bits: u32) -> (Vec<u32>, Vec<u32>) {
    let bits = bits.min(32).div_ceil(4) * 4;
    let mask = if bits >= 32 {
        u32::MAX
    } else {
        (1u32 << bits) - 1
    };
    let mut idx: Vec<usize> = (0..keys.len()).collect();
    idx.sort_by_key(|&i| keys[i] & mask);
    (
        idx.iter().map(|&i| keys[i]).collect(),
        idx.iter().map(|&i| values[i]).collect(),
    )
}
