//! GPU side of PatchMatch: the structs shared with `shaders/common/patchmatch.wgsl`, the
//! kernels, and running one reference view at one pyramid level.

use bytemuck::{Pod, Zeroable};
use comvs_core::geometry::{self, Mat3, Vec3};
use comvs_core::options::PatchMatchOptions;
use comvs_core::scene::{Intrinsics, ViewGeometry};

use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};

/// Mirrors WGSL `PatchMatchParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct PatchMatchParams {
    pub width: u32,
    pub height: u32,
    pub n_src: u32,
    pub top_k: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub depth_min: f32,
    pub depth_max: f32,
    pub sigma_color: f32,
    pub bad_cost: f32,
    pub colour: u32,
    pub seed: u32,
    pub perturbation: f32,
    pub geom_weight: f32,
    pub geom_max: f32,
    pub flags: u32,
    pub iteration: u32,
    pub sigma_spatial: f32,
}
const _: () = assert!(std::mem::size_of::<PatchMatchParams>() == 80);

pub const FLAG_GEOMETRIC: u32 = 1;

/// Mirrors WGSL `SourceCamera`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct SourceCamera {
    pub ref_to_src: [[f32; 4]; 3],
    pub src_to_ref: [[f32; 4]; 3],
    /// fx, fy, cx, cy at this level.
    pub k: [f32; 4],
    /// width, height, pixel offset in the concatenated buffers, unused.
    pub size: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<SourceCamera>() == 128);

/// Mirrors WGSL `UpsampleParams` (shaders/patchmatch_upsample.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct UpsampleParams {
    pub width: u32,
    pub height: u32,
    pub coarse_width: u32,
    pub coarse_height: u32,
    pub k: [f32; 4],
    pub coarse_k: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<UpsampleParams>() == 48);

pub fn k4(k: &Intrinsics) -> [f32; 4] {
    [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
}

/// Intrinsics at pyramid level `level` (each level halves, centred so K scales by 1/2).
pub fn level_intrinsics(k: &Intrinsics, level: u32) -> Intrinsics {
    let s = 0.5f64.powi(level as i32);
    Intrinsics {
        fx: k.fx * s,
        fy: k.fy * s,
        cx: k.cx * s,
        cy: k.cy * s,
    }
}

fn rows(r: &Mat3, t: Vec3) -> [[f32; 4]; 3] {
    [0, 1, 2].map(|i| [r[i][0] as f32, r[i][1] as f32, r[i][2] as f32, t[i] as f32])
}

/// Relative transforms between a reference and a source view, for the WGSL struct.
pub fn source_camera(
    reference: &ViewGeometry,
    source: &ViewGeometry,
    k: &Intrinsics,
    size: (u32, u32),
    offset: u32,
) -> SourceCamera {
    // x_s = R_s R_rᵀ x_r + (t_s − R_s R_rᵀ t_r)
    let r_rel = geometry::mat_mul(
        &source.pose.rotation,
        &geometry::transpose(&reference.pose.rotation),
    );
    let t_rel = geometry::sub(
        source.pose.translation,
        geometry::mat_vec(&r_rel, reference.pose.translation),
    );
    let r_inv = geometry::transpose(&r_rel);
    let t_inv = geometry::scale(geometry::mat_vec(&r_inv, t_rel), -1.0);
    SourceCamera {
        ref_to_src: rows(&r_rel, t_rel),
        src_to_ref: rows(&r_inv, t_inv),
        k: k4(k),
        size: [size.0, size.1, offset, 0],
    }
}

/// The PatchMatch kernels; init and propagate share one bind-group layout (the bindings of
/// `shaders/common/patchmatch.wgsl`), so one bind group serves both.
pub struct PatchMatchKernels {
    init: Kernel,
    propagate: Kernel,
    upsample: Kernel,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl PatchMatchKernels {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        let layout = gpu
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("patchmatch"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: false,
                            min_binding_size: None,
                        },
                        count: None,
                    },
                    storage_entry(1, true),
                    storage_entry(2, true),
                    storage_entry(3, true),
                    storage_entry(4, false),
                    storage_entry(5, false),
                    storage_entry(6, true),
                ],
            });
        Ok(Self {
            init: Kernel::with_layout(gpu, "patchmatch_init.wgsl", &layout)?,
            propagate: Kernel::with_layout(gpu, "patchmatch_propagate.wgsl", &layout)?,
            upsample: Kernel::new(gpu, "patchmatch_upsample.wgsl")?,
        })
    }
}

/// Everything one reference view needs on the GPU at one level.
pub struct LevelInputs<'a> {
    pub size: (u32, u32),
    pub k: Intrinsics,
    pub ref_image: &'a GpuBuffer<f32>,
    pub sources: &'a GpuBuffer<SourceCamera>,
    pub n_src: u32,
    pub src_images: &'a GpuBuffer<f32>,
    /// Source depth maps (geometric passes); any buffer otherwise.
    pub src_depths: &'a GpuBuffer<f32>,
    pub depth_range: (f32, f32),
}

/// The evolving state of one view: planes (camera normal, depth) and costs.
pub struct LevelState {
    pub planes: GpuBuffer<[f32; 4]>,
    pub costs: GpuBuffer<f32>,
}

impl PatchMatchKernels {
    fn params(
        &self,
        opts: &PatchMatchOptions,
        inp: &LevelInputs,
        colour: u32,
        iteration: u32,
        flags: u32,
    ) -> PatchMatchParams {
        PatchMatchParams {
            width: inp.size.0,
            height: inp.size.1,
            n_src: inp.n_src,
            top_k: opts.top_k,
            fx: inp.k.fx as f32,
            fy: inp.k.fy as f32,
            cx: inp.k.cx as f32,
            cy: inp.k.cy as f32,
            depth_min: inp.depth_range.0,
            depth_max: inp.depth_range.1,
            sigma_color: opts.sigma_color,
            bad_cost: opts.bad_cost,
            colour,
            seed: opts.seed,
            perturbation: opts.perturbation * 0.5f32.powi(iteration as i32),
            geom_weight: opts.geom_weight,
            geom_max: opts.geom_max_px,
            flags,
            iteration,
            sigma_spatial: opts.sigma_spatial,
        }
    }

    fn bind(
        &self,
        gpu: &Gpu,
        params: &PatchMatchParams,
        inp: &LevelInputs,
        state: &LevelState,
    ) -> wgpu::BindGroup {
        let uniform = gpu.uniform("patchmatch params", params);
        self.init.bind(
            gpu,
            &[
                uniform.as_entire_binding(),
                inp.sources.binding(),
                inp.ref_image.binding(),
                inp.src_images.binding(),
                state.planes.binding(),
                state.costs.binding(),
                inp.src_depths.binding(),
            ],
        )
    }

    /// Randomises invalid planes and computes every pixel's cost.
    pub fn init(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        opts: &PatchMatchOptions,
        inp: &LevelInputs,
        state: &LevelState,
        flags: u32,
    ) -> Result<(), GpuError> {
        let params = self.params(opts, inp, 0, 0, flags);
        let bind = self.bind(gpu, &params, inp, state);
        self.init
            .record_bound(gpu, encoder, image_groups(&self.init, inp.size), &bind)
    }

    /// `iterations` red–black iterations, numbered from `first_iteration` (perturbation scale).
    #[allow(clippy::too_many_arguments)]
    pub fn iterate(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        opts: &PatchMatchOptions,
        inp: &LevelInputs,
        state: &LevelState,
        iterations: u32,
        first_iteration: u32,
        flags: u32,
    ) -> Result<(), GpuError> {
        // One invocation per pixel of this colour (see patchmatch_propagate.wgsl).
        let groups = image_groups(&self.propagate, (inp.size.0.div_ceil(2), inp.size.1));
        for it in first_iteration..first_iteration + iterations {
            for colour in 0..2 {
                let params = self.params(opts, inp, colour, it, flags);
                let bind = self.bind(gpu, &params, inp, state);
                self.propagate.record_bound(gpu, encoder, groups, &bind)?;
            }
        }
        Ok(())
    }

    /// Fills `fine` from `coarse` planes (see patchmatch_upsample.wgsl).
    #[allow(clippy::too_many_arguments)]
    pub fn upsample(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        coarse: &GpuBuffer<[f32; 4]>,
        coarse_size: (u32, u32),
        coarse_k: &Intrinsics,
        fine: &GpuBuffer<[f32; 4]>,
        fine_size: (u32, u32),
        fine_k: &Intrinsics,
    ) -> Result<(), GpuError> {
        let params = UpsampleParams {
            width: fine_size.0,
            height: fine_size.1,
            coarse_width: coarse_size.0,
            coarse_height: coarse_size.1,
            k: k4(fine_k),
            coarse_k: k4(coarse_k),
        };
        let uniform = gpu.uniform("upsample params", &params);
        self.upsample.record_image(
            gpu,
            encoder,
            fine_size,
            &[
                uniform.as_entire_binding(),
                coarse.binding(),
                fine.binding(),
            ],
        )
    }
}

/// Workgroups covering `size` invocations in `kernel`'s 2-D workgroups.
fn image_groups(kernel: &Kernel, size: (u32, u32)) -> (u32, u32) {
    let [wx, wy, _] = kernel.workgroup_size();
    (size.0.div_ceil(wx), size.1.div_ceil(wy))
}
