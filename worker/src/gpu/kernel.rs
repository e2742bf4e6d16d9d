//! A compute kernel: one WGSL entry point (`main`) with its pipeline, bind-group layout and
//! workgroup size (read from the shader itself, so Rust and WGSL cannot disagree), and its
//! launch. Every kernel of every stage runs through this type, so a call site reads like a
//! function call: `kernel.record(gpu, &mut encoder, groups, &[a.binding(), b.binding()])`.

use super::{Gpu, GpuError, bind_group, dispatch, linear_workgroups, shader};

pub struct Kernel {
    pub name: &'static str,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    workgroup_size: [u32; 3],
    /// Bindings of group 0 the entry point uses: an automatic layout holds only those, so
    /// resources for the others (a helper's binding a kernel does not touch) are left out.
    /// Empty for an explicit layout, which holds every binding.
    used: Vec<u32>,
}

/// Threads per workgroup of the 1-D utility kernels (scan, sort, the rasterizer's per-Gaussian
/// passes): the WGSL `WORKGROUP` they declare; [`Kernel::new`] checks each one against it
/// where a caller sizes work by it.
pub const WORKGROUP: u32 = 256;

impl Kernel {
    /// `shaders/NAME` with includes resolved, with the layout WGSL's bindings imply.
    pub fn new(gpu: &Gpu, name: &'static str) -> Result<Self, GpuError> {
        let source = shader::compose(name).map_err(|e| GpuError::Shader {
            name: name.into(),
            message: e.to_string(),
        })?;
        Self::from_source(gpu, name, &source)
    }

    /// A kernel from composed WGSL text (a shader variant).
    pub fn from_source(gpu: &Gpu, name: &'static str, source: &str) -> Result<Self, GpuError> {
        let pipeline = gpu.compute_pipeline_wgsl(name, source, "main")?;
        let (workgroup_size, used) = reflect(name, source)?;
        Ok(Self {
            name,
            layout: pipeline.get_bind_group_layout(0),
            workgroup_size,
            used,
            pipeline,
        })
    }

    /// A kernel with an explicit bind-group layout, for kernels that share their bindings
    /// (one bind group serves them all).
    pub fn with_layout(
        gpu: &Gpu,
        name: &'static str,
        layout: &wgpu::BindGroupLayout,
    ) -> Result<Self, GpuError> {
        let source = shader::compose(name).map_err(|e| GpuError::Shader {
            name: name.into(),
            message: e.to_string(),
        })?;
        let pipeline_layout = gpu
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(name),
                bind_group_layouts: &[Some(layout)],
                immediate_size: 0,
            });
        let pipeline =
            gpu.compute_pipeline_source(name, &source, "main", Some(&pipeline_layout))?;
        let (workgroup_size, _) = reflect(name, &source)?;
        Ok(Self {
            name,
            layout: layout.clone(),
            workgroup_size,
            used: Vec::new(),
            pipeline,
        })
    }

    pub fn workgroup_size(&self) -> [u32; 3] {
        self.workgroup_size
    }

    /// Fails unless the shader's workgroup is `expected` threads along x (for callers that
    /// size their work by the workgroup).
    pub fn expect_workgroup(self, expected: u32) -> Result<Self, GpuError> {
        if self.workgroup_size[0] != expected {
            return Err(GpuError::Shader {
                name: self.name.into(),
                message: format!(
                    "workgroup size {:?}, the caller expects {expected} threads",
                    self.workgroup_size
                ),
            });
        }
        Ok(self)
    }

    /// A bind group with `resources` at bindings 0, 1, 2, … (those the kernel does not use
    /// are dropped when its layout is automatic).
    pub fn bind(&self, gpu: &Gpu, resources: &[wgpu::BindingResource<'_>]) -> wgpu::BindGroup {
        if self.used.is_empty() {
            return bind_group(gpu, self.name, &self.layout, resources);
        }
        let entries: Vec<wgpu::BindGroupEntry> = resources
            .iter()
            .enumerate()
            .filter(|(i, _)| self.used.contains(&(*i as u32)))
            .map(|(i, r)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: r.clone(),
            })
            .collect();
        gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.name),
            layout: &self.layout,
            entries: &entries,
        })
    }

    /// Records the kernel over `groups` workgroups with a prepared bind group.
    pub fn record_bound(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        groups: (u32, u32),
        bind: &wgpu::BindGroup,
    ) -> Result<(), GpuError> {
        if groups.0 == 0 || groups.1 == 0 {
            return Ok(());
        }
        gpu.check_workgroups(self.name, groups)?;
        let profiled = gpu.profile_pass(self.name);
        dispatch(
            encoder,
            self.name,
            &self.pipeline,
            bind,
            groups,
            profiled.as_ref().map(|(q, i)| (q, *i)),
        );
        Ok(())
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
        let bind = self.bind(gpu, resources);
        self.record_bound(gpu, encoder, groups, &bind)
    }

    /// [`Kernel::record`] for `n` invocations of a 1-D kernel (folded 2-D launch; the shader
    /// recovers its index with `linear_index` from `shaders/common/dispatch.wgsl`).
    pub fn record_linear(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        n: u32,
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<(), GpuError> {
        let groups = n.div_ceil(self.workgroup_size[0]);
        self.record_workgroups(gpu, encoder, groups, resources)
    }

    /// [`Kernel::record`] over `groups` workgroups in a 1-D folded launch (one workgroup per
    /// block of work; the shader recovers its index with `linear_index(wid, nwg, 0u, 1u)`).
    pub fn record_workgroups(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        groups: u32,
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<(), GpuError> {
        let groups = linear_workgroups(groups, 1, gpu.limits.max_compute_workgroups_per_dimension);
        self.record(gpu, encoder, groups, resources)
    }

    /// [`Kernel::record`] over an image of `size` pixels, one invocation per pixel, in the
    /// shader's 2-D workgroups.
    pub fn record_image(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        size: (u32, u32),
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<(), GpuError> {
        let [wx, wy, _] = self.workgroup_size;
        self.record(
            gpu,
            encoder,
            (size.0.div_ceil(wx), size.1.div_ceil(wy)),
            resources,
        )
    }
}

/// The `@workgroup_size` of entry point `main` and the group-0 bindings it uses, by reflection.
fn reflect(name: &str, source: &str) -> Result<([u32; 3], Vec<u32>), GpuError> {
    let bad = |message: String| GpuError::Shader {
        name: name.into(),
        message,
    };
    let module = naga::front::wgsl::parse_str(source).map_err(|e| bad(e.emit_to_string(source)))?;
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| bad(e.emit_to_string(source)))?;
    let (index, entry) = module
        .entry_points
        .iter()
        .enumerate()
        .find(|(_, e)| e.name == "main")
        .ok_or_else(|| bad("no entry point `main`".into()))?;
    let uses = info.get_entry_point(index);
    let mut used: Vec<u32> = module
        .global_variables
        .iter()
        .filter(|(handle, _)| !uses[*handle].is_empty())
        .filter_map(|(_, var)| var.binding.as_ref())
        .filter(|b| b.group == 0)
        .map(|b| b.binding)
        .collect();
    used.sort_unstable();
    Ok((entry.workgroup_size, used))
}
