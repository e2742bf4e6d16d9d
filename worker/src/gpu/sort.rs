//! Stable LSD radix sort of (u32 key, u32 value) pairs on the GPU, 4 bits per pass
//! (`sort_radix_histogram.wgsl`, the scan, `sort_radix_scatter.wgsl`). Only the low `bits` of
//! the keys are sorted, so the tile-id pass costs ceil(log2(tiles) / 4) passes, not 8. On a
//! CPU device with one subgroup size the scatter ranks by subgroup broadcasts
//! (`sort_radix_scatter_subgroup.wgsl`, [`broadcast_rank_lanes`]).

use bytemuck::{Pod, Zeroable};

use super::kernel::{Kernel, WORKGROUP};
use super::scan::Scan;
use super::shader;
use super::{Gpu, GpuBuffer, GpuError};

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
    scatter: Kernel,
}

/// The subgroup size for which the scatter ranks a block's keys by constant-lane broadcasts:
/// a CPU device's one subgroup size, where it divides the 16 digits. On lavapipe (8 lanes at
/// 256-bit vectors) a shared-memory load is a loop over the lanes and such a broadcast one
/// shuffle; a GPU's shared memory is fast and its subgroup size may vary, so it keeps the
/// three-barrier kernel.
pub fn broadcast_rank_lanes(gpu: &Gpu) -> Option<u32> {
    let (lo, hi) = (gpu.adapter.subgroup_min_size, gpu.adapter.subgroup_max_size);
    (gpu.is_cpu()
        && gpu.features.contains(wgpu::Features::SUBGROUP)
        && lo == hi
        && matches!(lo, 4 | 8 | 16))
    .then_some(lo)
}

const SCATTER_SUBGROUP: &str = "sort_radix_scatter_subgroup.wgsl";

/// `return t(0) + t(1) + ... ;` over `lanes` lanes.
fn lane_sum(lanes: u32, term: impl Fn(u32) -> String) -> String {
    let terms: Vec<String> = (0..lanes).map(term).collect();
    format!("return {};", terms.join(" + "))
}

/// The bodies of the subgroup scatter's three broadcast sums for `lanes` lanes.
fn broadcast_bodies(lanes: u32) -> [String; 3] {
    [
        lane_sum(lanes, |k| {
            format!("u32(subgroupBroadcast(digit, {k}u) == digit && {k}u < lane)")
        }),
        lane_sum(lanes, |k| {
            format!("u32(subgroupBroadcast(digit, {k}u) == d)")
        }),
        lane_sum(lanes, |k| {
            format!("select(0u, subgroupBroadcast(x, {k}u), {k}u < lane)")
        }),
    ]
}

/// `sort_radix_scatter_subgroup.wgsl` for subgroups of `lanes` (4, 8 or 16) invocations. The
/// file holds the text for 8; the sums and sizes are written for `lanes`, and the file's
/// text must be what [`broadcast_bodies`] writes for 8.
pub fn scatter_subgroup_source(lanes: u32) -> Result<String, GpuError> {
    let bad = |message: String| GpuError::Shader {
        name: SCATTER_SUBGROUP.into(),
        message,
    };
    if !matches!(lanes, 4 | 8 | 16) {
        return Err(bad(format!("subgroups of {lanes} lanes (4, 8 or 16 only)")));
    }
    let mut source = shader::compose(SCATTER_SUBGROUP).map_err(|e| bad(e.to_string()))?;
    let edits = [
        (
            "const SG: u32 = 8u;".to_owned(),
            format!("const SG: u32 = {lanes}u;"),
        ),
        (
            "array<u32, 512>".to_owned(),
            format!("array<u32, {}>", WORKGROUP / lanes * DIGITS),
        ),
    ];
    let sums = broadcast_bodies(8).into_iter().zip(broadcast_bodies(lanes));
    for (eight, wanted) in edits.into_iter().chain(sums) {
        if source.matches(&eight).count() != 1 {
            return Err(bad(format!("expected one {eight:?} in the file")));
        }
        source = source.replace(&eight, &wanted);
    }
    Ok(source)
}

impl RadixSort {
    /// The sort with the device's scatter ([`broadcast_rank_lanes`]).
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Self::with_subgroup_scatter(gpu, broadcast_rank_lanes(gpu))
    }

    /// The sort with the subgroup scatter for `lanes`-lane subgroups, or with the three-barrier
    /// scatter (`None`). Both sort the same (test: subgroup_scatter_matches_shared_scatter).
    pub fn with_subgroup_scatter(gpu: &Gpu, lanes: Option<u32>) -> Result<Self, GpuError> {
        let scatter = match lanes {
            Some(lanes) => {
                Kernel::from_source(gpu, SCATTER_SUBGROUP, &scatter_subgroup_source(lanes)?)?
            }
            None => Kernel::new(gpu, "sort_radix_scatter.wgsl")?,
        };
        Ok(Self {
            histogram: Kernel::new(gpu, "sort_radix_histogram.wgsl")?
                .expect_workgroup(WORKGROUP)?,
            scatter: scatter.expect_workgroup(WORKGROUP)?,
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
            self.histogram.record_linear(
                gpu,
                encoder,
                n,
                &[uniform.as_entire_binding(), src.0.binding(), hist.binding()],
            )?;
            scan.record(gpu, encoder, &plan, &hist)?;
            self.scatter.record_linear(
                gpu,
                encoder,
                n,
                &[
                    uniform.as_entire_binding(),
                    src.0.binding(),
                    src.1.binding(),
                    hist.binding(),
                    dst.0.binding(),
                    dst.1.binding(),
                ],
            )?;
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
