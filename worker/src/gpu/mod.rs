//! GPU runtime: device creation, typed storage buffers, WGSL composition, the [`Kernel`]
//! type every kernel runs through, and the data-parallel building blocks several stages use
//! (prefix [`scan`], radix [`sort`], and their subgroup kernels for CPU drivers, [`lanes`]).
//!
//! Every kernel runs through wgpu compute shaders; on machines without a GPU, Mesa's lavapipe
//! (Vulkan on the CPU) runs the same shaders, which is how tests and CI exercise them.

pub mod buffer;
pub mod device;
pub mod kernel;
pub mod lanes;
pub mod profile;
pub mod scan;
pub mod shader;
pub mod sort;

pub use buffer::GpuBuffer;
pub use device::{Gpu, GpuError};
pub use kernel::Kernel;
pub use profile::KernelTime;
pub use shader::{ShaderError, compose};

/// Workgroup counts for a 1-D kernel of `n` invocations with `workgroup_size` threads, folded
/// into two dimensions so more than 65,535 workgroups can be launched. The shader recovers the
/// linear index with `linear_index` from `shaders/common/dispatch.wgsl`.
pub fn linear_workgroups(n: u32, workgroup_size: u32, max_per_dim: u32) -> (u32, u32) {
    let groups = n.div_ceil(workgroup_size);
    if groups <= max_per_dim {
        (groups, 1)
    } else {
        (max_per_dim, groups.div_ceil(max_per_dim))
    }
}

/// A bind group whose entry `i` is `resources[i]` (every kernel binds 0, 1, 2, … in order).
pub fn bind_group(
    gpu: &Gpu,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    resources: &[wgpu::BindingResource<'_>],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = resources
        .iter()
        .enumerate()
        .map(|(i, r)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: r.clone(),
        })
        .collect();
    gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// Records one compute pass named `label` running `pipeline` over `groups` workgroups with
/// `bind` at group 0; with `timestamps` (a query set and an even index), it writes the pass's
/// start and end times there ([`profile`]).
pub fn dispatch(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::ComputePipeline,
    bind: &wgpu::BindGroup,
    groups: (u32, u32),
    timestamps: Option<(&wgpu::QuerySet, u32)>,
) {
    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
        label: Some(label),
        timestamp_writes: timestamps.map(|(query_set, i)| wgpu::ComputePassTimestampWrites {
            query_set,
            beginning_of_pass_write_index: Some(i),
            end_of_pass_write_index: Some(i + 1),
        }),
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind, &[]);
    pass.dispatch_workgroups(groups.0, groups.1, 1);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_workgroups_cover_all_invocations() {
        for n in [0, 1, 63, 64, 65, 64 * 65_535, 64 * 65_535 + 1, 10_000_000] {
            let (x, y) = linear_workgroups(n, 64, 65_535);
            assert!(x <= 65_535 && y <= 65_535);
            assert!(x as u64 * y as u64 * 64 >= n as u64, "{n}");
            // No more than one row of workgroups is wasted.
            assert!(y == 1 || (x as u64 * (y as u64 - 1)) * 64 < n as u64);
        }
    }
}
