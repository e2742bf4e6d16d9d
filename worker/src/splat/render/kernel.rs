//! A compute pipeline plus its 1-D or tiled launch, shared by the rasterizer's kernels.

use crate::gpu::{Gpu, GpuError, bind_group, dispatch, linear_workgroups};

/// One WGSL entry point (`main`) with an automatic bind-group layout.
pub struct Kernel {
    pub name: &'static str,
    pipeline: wgpu::ComputePipeline,
}

/// Threads per workgroup of every 1-D kernel of the rasterizer (the WGSL `WORKGROUP`).
pub const WORKGROUP: u32 = 256;

impl Kernel {
    pub fn new(gpu: &Gpu, name: &'static str) -> Result<Self, GpuError> {
        Ok(Self {
            name,
            pipeline: gpu.compute_pipeline(name, "main")?,
        })
    }

    pub fn from_source(gpu: &Gpu, name: &'static str, source: &str) -> Result<Self, GpuError> {
        Ok(Self {
            name,
            pipeline: gpu.compute_pipeline_wgsl(name, source, "main")?,
        })
    }

    /// Records the kernel over `groups` workgroups with `resources` at bindings 0, 1, 2, ….
    pub fn record(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        groups: (u32, u32),
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<(), GpuError> {
        if groups.0 == 0 || groups.1 == 0 {
            return Ok(());
        }
        gpu.check_workgroups(self.name, groups)?;
        let layout = self.pipeline.get_bind_group_layout(0);
        let bind = bind_group(gpu, self.name, &layout, resources);
        dispatch(encoder, &self.pipeline, &bind, groups);
        Ok(())
    }

    /// [`Kernel::record`] for `n` invocations of a 1-D kernel (folded 2-D launch).
    pub fn record_linear(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        n: u32,
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<(), GpuError> {
        let groups = linear_workgroups(
            n,
            WORKGROUP,
            gpu.limits.max_compute_workgroups_per_dimension,
        );
        self.record(gpu, encoder, groups, resources)
    }
}
