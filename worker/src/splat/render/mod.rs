//! The tile rasterizer on the GPU, forward and backward (ARCHITECTURE.md, "Planar Gaussians").
//!
//! Forward, per view:
//! 1. `splat_project` — per Gaussian: EWA projection (0.3 px low-pass), SH colour, planar
//!    normal and distance, tile rectangle, exact count of the tiles its ellipse meets, depth
//!    key.
//! 2. Stable radix sort of the Gaussians by depth (32-bit keys).
//! 3. `splat_gather_counts` + exclusive scan → each Gaussian's first intersection slot and the
//!    total number of intersections.
//! 4. The intersection buffers are sized. [`Rasterizer::forward`] reads the total back
//!    (4 bytes, a full stall: its one sync point). [`Rasterizer::forward_bounded`] reads
//!    nothing: it takes a capacity, pads the slots past the total
//!    (`splat_bound_intersections`), drops those past the capacity (the farthest Gaussians in
//!    depth order) and records the total it needed on the device, for the caller to read at a
//!    sync point of its own ([`ViewCapacities`], the trainer's loop).
//! 5. `splat_emit` — (tile id, Gaussian) pairs in depth order; stable radix sort by tile id
//!    (only the bits the tile count needs) keeps the depth order inside each tile. Two stable
//!    32-bit sorts replace 3DGS's 64-bit (tile | depth) key, which WGSL cannot hold.
//! 6. `splat_tile_ranges`, then `splat_rasterize` per 16×16 tile.
//!
//! Backward: `splat_rasterize_backward` accumulates per-Gaussian gradients of the projected
//! record with float atomics ([`Accumulation`]), then `splat_project_backward` chains them to
//! the parameters, one thread per Gaussian. Where the adapter has subgroups,
//! `splat_rasterize_backward_subgroup` walks a subgroup's pixels through their tile's list in
//! lockstep and sums each entry's gradient over the subgroup before one lane's atomics.

mod capacity;
pub mod params;

pub use capacity::ViewCapacities;
pub use params::{
    BoundParams, CPU_TILE, CountParams, GPU_TILE, RenderOptions, SplatParams, default_tile, tiles,
};

use comvs_core::scene::ViewGeometry;

use super::gaussians::GpuGaussians;
use super::window::record_windows;
use crate::gpu::scan::Scan;
use crate::gpu::sort::{RadixSort, key_bits};
use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel, shader};

/// Floats per Gaussian in the projected record (WGSL `PROJ_STRIDE`).
pub const PROJ_STRIDE: usize = 16;
/// Floats per pixel of a rendered frame (WGSL `OUT_STRIDE`): 0–2 rgb, 3 alpha, 4–6 normal,
/// 7 plane distance, 8 depth D/(−N·r), 9 expected depth, 10 median depth, 11 final
/// transmittance. Upstream gradients use the same layout (channels 0–9; the median depth has
/// no gradient).
pub const OUT_STRIDE: usize = 12;

pub mod channel {
    pub const RGB: usize = 0;
    pub const ALPHA: usize = 3;
    pub const NORMAL: usize = 4;
    pub const DISTANCE: usize = 7;
    pub const DEPTH: usize = 8;
    pub const EXPECTED_DEPTH: usize = 9;
    pub const MEDIAN_DEPTH: usize = 10;
    pub const TRANSMITTANCE: usize = 11;
}

/// How the backward rasterizer sums per-pixel gradients into each Gaussian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accumulation {
    /// `atomic<f32>` adds (needs SHADER_FLOAT32_ATOMIC).
    NativeAtomic,
    /// Compare-exchange loop on the bits of an `atomic<u32>`: every adapter.
    CompareExchange,
}

/// Every kernel of the rasterizer, compiled once.
pub struct Rasterizer {
    project: Kernel,
    gather: Kernel,
    bound: Kernel,
    emit: Kernel,
    ranges: Kernel,
    rasterize: Kernel,
    rasterize_backward_cas: Kernel,
    rasterize_backward_native: Option<Kernel>,
    project_backward: Kernel,
    pub sort: RadixSort,
    pub scan: Scan,
    /// Tile side in pixels ([`default_tile`]).
    tile: u32,
    /// The backward sums each subgroup's pixels before its atomics.
    subgroups: bool,
    /// Tests: fill every buffer a kernel writes with this bit pattern before it runs, so a
    /// value a kernel forgets to write shows up (wgpu zero-fills new buffers otherwise).
    pub poison: Option<u32>,
}

/// The GPU buffers of one rendered view, kept for its backward pass.
pub struct Frame {
    pub camera: ViewGeometry,
    pub options: RenderOptions,
    pub params: SplatParams,
    uniform: wgpu::Buffer,
    pub projected: GpuBuffer<f32>,
    pub tile_counts: GpuBuffer<u32>,
    /// Gaussian ids in depth order (culled ones last).
    pub depth_order: GpuBuffer<u32>,
    /// Entries of `tile_keys`/`tile_values`: the exact intersection count, or a bounded
    /// render's capacity (padding included).
    pub intersection_slots: u32,
    /// Tile-sorted intersections: tile ids and Gaussian ids.
    pub tile_keys: GpuBuffer<u32>,
    pub tile_values: GpuBuffer<u32>,
    pub ranges: GpuBuffer<u32>,
    /// `OUT_STRIDE` floats per pixel.
    pub image: GpuBuffer<f32>,
    pub last_entry: GpuBuffer<u32>,
}

impl Frame {
    /// Bytes of the buffers a render of `n` Gaussians allocates, its temporaries (sort
    /// scratch, tile rectangles, keys, offsets) included: the render's share of device memory.
    pub fn bytes(&self, n: usize) -> u64 {
        let kept = self.projected.size_bytes()
            + self.tile_counts.size_bytes()
            + self.depth_order.size_bytes()
            + self.tile_keys.size_bytes()
            + self.tile_values.size_bytes()
            + self.ranges.size_bytes()
            + self.image.size_bytes()
            + self.last_entry.size_bytes();
        // Tile rectangles (4), depth keys, two sort scratch arrays, offsets (n + 1), and the
        // intersections' two sort scratch arrays.
        kept + (n as u64 * 8 + 1) * 4 + 2 * self.tile_keys.size_bytes()
    }
}

/// How a render sizes its intersection buffers.
#[derive(Clone, Copy)]
enum Sizing<'a> {
    /// Read the exact count back.
    Exact,
    /// `capacity` slots; the count is max-ed into `needed[slot]`.
    Bounded {
        capacity: u32,
        needed: &'a GpuBuffer<u32>,
        slot: u32,
    },
}

fn count_uniform(gpu: &Gpu, n: u32, camera: &ViewGeometry, tile: u32) -> wgpu::Buffer {
    gpu.uniform("splat counts", &CountParams::new(n, camera, tile))
}

/// Copies one `u32` of `buf` back to the CPU (a full stall).
fn read_u32(gpu: &Gpu, buf: &GpuBuffer<u32>, index: usize) -> Result<u32, GpuError> {
    let one = gpu.storage::<u32>("read one", 1)?;
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(&buf.buffer, index as u64 * 4, &one.buffer, 0, 4);
    gpu.queue.submit([enc.finish()]);
    Ok(gpu.read_back(&one)?[0])
}

/// The body of the subgroup backward's sums (`subgroup_sum_*`).
const SUBGROUP_SUM: &str = "return subgroupAdd(x);";

/// The subgroup size for which the subgroup backward sums by constant-lane broadcasts: a CPU
/// device's one subgroup size, where whole subgroups fill a tile's workgroup. On lavapipe a
/// `subgroupAdd` is a scalar loop over the lanes with a branch each, a broadcast from a
/// constant lane one extract; the backward ran 1.6x faster so (`cargo bench --bench splat --
/// --scene`). GPUs keep their reductions.
fn broadcast_sum_lanes(gpu: &Gpu, tile: u32) -> Option<u32> {
    let (lo, hi) = (gpu.adapter.subgroup_min_size, gpu.adapter.subgroup_max_size);
    let pixels = tile * tile;
    (gpu.is_cpu() && lo == hi && (1..=64).contains(&lo) && pixels.is_multiple_of(lo)).then_some(lo)
}

/// `return x_0 + x_1 + ... ;` over `lanes` constant-lane broadcasts.
fn broadcast_sum(lanes: u32) -> String {
    let terms: Vec<String> = (0..lanes)
        .map(|k| format!("subgroupBroadcast(x, {k}u)"))
        .collect();
    format!("return {};", terms.join(" + "))
}

/// `name` composed for tiles of side `tile`: WGSL's `TILE` (common/splat.wgsl) and the
/// rasterizer's 16 x 16 workgroups (one workgroup per tile) take the size; `swap` replaces
/// one included file with another (a variant); `lanes` sums subgroups by broadcasts
/// ([`broadcast_sum_lanes`]).
fn tiled_source(
    name: &'static str,
    tile: u32,
    swap: Option<(&str, &'static str)>,
    lanes: Option<u32>,
) -> Result<String, GpuError> {
    let source = shader::compose_with(name, &|p| match swap {
        Some((from, to)) if p == from => shader::source(to),
        _ => shader::source(p),
    })
    .map_err(|e| GpuError::Shader {
        name: name.into(),
        message: e.to_string(),
    })?;
    const DEFAULT: &str = "const TILE: u32 = 16u;";
    let source = match lanes {
        Some(lanes) => source.replace(SUBGROUP_SUM, &broadcast_sum(lanes)),
        None => source,
    };
    Ok(source
        .replace(DEFAULT, &format!("const TILE: u32 = {tile}u;"))
        .replace(
            "@workgroup_size(16, 16)",
            &format!("@workgroup_size({tile}, {tile})"),
        ))
}

impl Rasterizer {
    /// A rasterizer with the device's tile size ([`default_tile`]).
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Self::with_tile(gpu, default_tile(gpu))
    }

    /// A rasterizer with tiles of `tile` x `tile` pixels (one workgroup each: at most 16, the
    /// 256 invocations every device runs). Renders do not depend on it. Where the adapter has
    /// subgroups, the backward sums each subgroup's pixels before its atomics
    /// (`splat_rasterize_backward_subgroup.wgsl`).
    pub fn with_tile(gpu: &Gpu, tile: u32) -> Result<Self, GpuError> {
        Self::build(gpu, tile, gpu.features.contains(wgpu::Features::SUBGROUP))
    }

    /// [`Rasterizer::with_tile`] with the per-pixel backward even where subgroups exist (the
    /// tests compare the two).
    pub fn with_tile_per_pixel(gpu: &Gpu, tile: u32) -> Result<Self, GpuError> {
        Self::build(gpu, tile, false)
    }

    fn build(gpu: &Gpu, tile: u32, subgroups: bool) -> Result<Self, GpuError> {
        if !(1..=GPU_TILE).contains(&tile) {
            return Err(GpuError::TooLarge {
                what: "rasterizer tile".into(),
                message: format!("{tile} pixels; the side must be 1 to {GPU_TILE}"),
            });
        }
        let lanes = if subgroups {
            broadcast_sum_lanes(gpu, tile)
        } else {
            None
        };
        let kernel = |name: &'static str| {
            Kernel::from_source(gpu, name, &tiled_source(name, tile, None, lanes)?)
        };
        let (backward, backward_native) = if subgroups {
            (
                "splat_rasterize_backward_subgroup.wgsl",
                "splat_rasterize_backward_subgroup.wgsl (native atomics)",
            )
        } else {
            (
                "splat_rasterize_backward.wgsl",
                "splat_rasterize_backward.wgsl (native atomics)",
            )
        };
        let native = if gpu.features.contains(wgpu::Features::SHADER_FLOAT32_ATOMIC) {
            let source = tiled_source(
                backward,
                tile,
                Some((
                    "common/splat_grad_cas.wgsl",
                    "common/splat_grad_native.wgsl",
                )),
                lanes,
            )?;
            Some(Kernel::from_source(gpu, backward_native, &source)?)
        } else {
            None
        };
        Ok(Self {
            project: kernel("splat_project.wgsl")?,
            gather: kernel("splat_gather_counts.wgsl")?,
            bound: kernel("splat_bound_intersections.wgsl")?,
            emit: kernel("splat_emit.wgsl")?,
            ranges: kernel("splat_tile_ranges.wgsl")?,
            rasterize: kernel(if subgroups {
                "splat_rasterize_subgroup.wgsl"
            } else {
                "splat_rasterize.wgsl"
            })?,
            rasterize_backward_cas: kernel(backward)?,
            rasterize_backward_native: native,
            project_backward: kernel("splat_project_backward.wgsl")?,
            sort: RadixSort::new(gpu)?,
            scan: Scan::new(gpu)?,
            tile,
            subgroups,
            poison: None,
        })
    }

    /// Whether the backward sums over subgroups ([`Rasterizer::with_tile`]).
    pub fn subgroup_backward(&self) -> bool {
        self.subgroups
    }

    /// Tile side in pixels.
    pub fn tile(&self) -> u32 {
        self.tile
    }

    /// An output buffer, poisoned when [`Rasterizer::poison`] is set.
    fn output<T: bytemuck::Pod>(
        &self,
        gpu: &Gpu,
        label: &str,
        len: usize,
    ) -> Result<GpuBuffer<T>, GpuError> {
        let buf = gpu.storage::<T>(label, len)?;
        if let Some(bits) = self.poison {
            let bytes = (len * std::mem::size_of::<T>()).next_multiple_of(4);
            if bytes > 0 {
                let fill: Vec<u32> = vec![bits; bytes / 4];
                gpu.queue
                    .write_buffer(&buf.buffer, 0, bytemuck::cast_slice(&fill));
            }
        }
        Ok(buf)
    }

    /// The fastest accumulation this adapter supports.
    pub fn best_accumulation(&self) -> Accumulation {
        if self.rasterize_backward_native.is_some() {
            Accumulation::NativeAtomic
        } else {
            Accumulation::CompareExchange
        }
    }

    /// Renders `gaussians` from `camera`. One read-back (the intersection count) happens in
    /// the middle; the returned frame's buffers are complete once the queue drains.
    pub fn forward(
        &self,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        camera: &ViewGeometry,
        options: &RenderOptions,
    ) -> Result<Frame, GpuError> {
        self.forward_sized(gpu, gaussians, camera, options, Sizing::Exact)
    }

    /// [`Rasterizer::forward`] without the read-back: the intersection buffers hold
    /// `capacity` slots. A render that needs more drops the slots past them — those of the
    /// farthest Gaussians in depth order, so it renders the nearest ones exactly — and either
    /// way the count it needed is max-ed into `needed[slot]` on the device.
    #[allow(clippy::too_many_arguments)]
    pub fn forward_bounded(
        &self,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        camera: &ViewGeometry,
        options: &RenderOptions,
        capacity: u32,
        needed: &GpuBuffer<u32>,
        slot: u32,
    ) -> Result<Frame, GpuError> {
        assert!((slot as usize) < needed.len, "needed[{slot}] out of range");
        self.forward_sized(
            gpu,
            gaussians,
            camera,
            options,
            Sizing::Bounded {
                capacity,
                needed,
                slot,
            },
        )
    }

    fn forward_sized(
        &self,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        camera: &ViewGeometry,
        options: &RenderOptions,
        sizing: Sizing<'_>,
    ) -> Result<Frame, GpuError> {
        // Callers validate options where they are made (CLI, presets); nonsense here is a bug.
        debug_assert!(options.validate().is_ok(), "{:?}", options.validate());
        let n = gaussians.len;
        let params = SplatParams::new(camera, options, n, gaussians.sh_coeffs(), self.tile);
        let uniform = gpu.uniform("splat params", &params);
        let nu = n as usize;
        // At least one record: the subgroup kernels bind it as vec4s (16 bytes at least).
        let projected = self.output::<f32>(gpu, "splat projected", nu.max(1) * PROJ_STRIDE)?;
        let tile_rect = self.output::<u32>(gpu, "splat tile rect", nu * 4)?;
        let tile_counts = self.output::<u32>(gpu, "splat tile counts", nu)?;
        let depth_keys = self.output::<u32>(gpu, "splat depth keys", nu)?;
        let depth_order = self.output::<u32>(gpu, "splat depth order", nu)?;
        let tmp_keys = gpu.storage::<u32>("splat sort scratch keys", nu)?;
        let tmp_values = gpu.storage::<u32>("splat sort scratch values", nu)?;
        let offsets = self.output::<u32>(gpu, "splat offsets", nu + 1)?;

        let mut enc = gpu.device.create_command_encoder(&Default::default());
        let stride = gaussians.stride();
        for window in record_windows(gpu, n, stride) {
            let window_uniform = window.uniform(gpu);
            self.project.record_linear(
                gpu,
                &mut enc,
                window.count,
                &[
                    uniform.as_entire_binding(),
                    window.bind(&gaussians.buffer, stride),
                    window_uniform.as_entire_binding(),
                    projected.binding(),
                    tile_rect.binding(),
                    tile_counts.binding(),
                    depth_keys.binding(),
                    depth_order.binding(),
                ],
            )?;
        }
        self.sort.record(
            gpu,
            &self.scan,
            &mut enc,
            n,
            32,
            &depth_keys,
            &depth_order,
            &tmp_keys,
            &tmp_values,
        )?;
        let counts_uniform = count_uniform(gpu, n, camera, self.tile);
        self.gather.record_linear(
            gpu,
            &mut enc,
            n + 1,
            &[
                counts_uniform.as_entire_binding(),
                depth_order.binding(),
                tile_counts.binding(),
                offsets.binding(),
            ],
        )?;
        let plan = self.scan.plan(gpu, n + 1)?;
        self.scan.record(gpu, &mut enc, &plan, &offsets)?;
        let total = match sizing {
            Sizing::Exact => {
                gpu.queue.submit([enc.finish()]);
                enc = gpu.device.create_command_encoder(&Default::default());
                // Sync point: the intersection count sizes the buffers below.
                read_u32(gpu, &offsets, nu)?
            }
            Sizing::Bounded { capacity, .. } => capacity,
        };

        let m = total as usize;
        let tile_keys = self.output::<u32>(gpu, "splat tile keys", m)?;
        let tile_values = self.output::<u32>(gpu, "splat tile values", m)?;
        let tmp_keys = gpu.storage::<u32>("splat tile sort scratch keys", m)?;
        let tmp_values = gpu.storage::<u32>("splat tile sort scratch values", m)?;
        let (tx, ty) = tiles(camera, self.tile);
        let ranges = gpu.storage::<u32>("splat tile ranges", (tx * ty * 2) as usize)?;
        let image = self.output::<f32>(gpu, "splat image", camera.pixels() * OUT_STRIDE)?;
        let last_entry = self.output::<u32>(gpu, "splat last entry", camera.pixels())?;

        if let Sizing::Bounded {
            capacity,
            needed,
            slot,
        } = sizing
        {
            let bound = gpu.uniform(
                "splat bound params",
                &BoundParams {
                    n_gaussians: n,
                    n_tiles: tx * ty,
                    capacity,
                    slot,
                },
            );
            // At least one invocation: the first records the count even with no slots.
            self.bound.record_linear(
                gpu,
                &mut enc,
                capacity.max(1),
                &[
                    bound.as_entire_binding(),
                    offsets.binding(),
                    tile_keys.binding(),
                    tile_values.binding(),
                    needed.binding(),
                ],
            )?;
        }
        self.emit.record_linear(
            gpu,
            &mut enc,
            n,
            &[
                counts_uniform.as_entire_binding(),
                depth_order.binding(),
                offsets.binding(),
                tile_rect.binding(),
                tile_keys.binding(),
                tile_values.binding(),
                projected.binding(),
            ],
        )?;
        // Tile ids and the padding key n_tiles (see splat_emit.wgsl).
        self.sort.record(
            gpu,
            &self.scan,
            &mut enc,
            total,
            key_bits(tx * ty + 1),
            &tile_keys,
            &tile_values,
            &tmp_keys,
            &tmp_values,
        )?;
        enc.clear_buffer(&ranges.buffer, 0, None);
        let ranges_uniform = count_uniform(gpu, total, camera, self.tile);
        self.ranges.record_linear(
            gpu,
            &mut enc,
            total,
            &[
                ranges_uniform.as_entire_binding(),
                tile_keys.binding(),
                ranges.binding(),
            ],
        )?;
        self.rasterize.record(
            gpu,
            &mut enc,
            (tx, ty),
            &[
                uniform.as_entire_binding(),
                ranges.binding(),
                tile_values.binding(),
                projected.binding(),
                image.binding(),
                last_entry.binding(),
            ],
        )?;
        gpu.queue.submit([enc.finish()]);
        Ok(Frame {
            camera: *camera,
            options: *options,
            params,
            uniform,
            projected,
            tile_counts,
            depth_order,
            intersection_slots: m as u32,
            tile_keys,
            tile_values,
            ranges,
            image,
            last_entry,
        })
    }

    /// Gradients of every Gaussian parameter (same flat layout as the Gaussians) from upstream
    /// gradients `grad_image` (`OUT_STRIDE` floats per pixel) of `frame`, in new buffers.
    /// No read-back.
    pub fn backward(
        &self,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        frame: &Frame,
        grad_image: &GpuBuffer<f32>,
        accumulation: Accumulation,
    ) -> Result<GpuBuffer<f32>, GpuError> {
        let out = BackwardBuffers::new(gpu, gaussians.len as usize, gaussians.buffer.len)?;
        self.backward_into(gpu, gaussians, frame, grad_image, accumulation, &out)?;
        Ok(out.grads)
    }

    /// [`Rasterizer::backward`] into caller-owned buffers (a trainer reuses them every
    /// iteration): the parameter gradients of the first `gaussians.len` records, and the
    /// gradients of each Gaussian's projected record (`PROJ_STRIDE` floats; 0–1 are the
    /// screen-space mean, what densification's statistics read). No read-back.
    pub fn backward_into(
        &self,
        gpu: &Gpu,
        gaussians: &GpuGaussians,
        frame: &Frame,
        grad_image: &GpuBuffer<f32>,
        accumulation: Accumulation,
        out: &BackwardBuffers,
    ) -> Result<(), GpuError> {
        let n = gaussians.len as usize;
        if out.grad_projected.len < n * PROJ_STRIDE || out.grads.len < gaussians.buffer.len {
            return Err(GpuError::TooLarge {
                what: "backward buffers".into(),
                message: format!(
                    "sized for {} floats of gradients, the Gaussians need {}",
                    out.grads.len, gaussians.buffer.len
                ),
            });
        }
        let raster = match accumulation {
            Accumulation::CompareExchange => &self.rasterize_backward_cas,
            Accumulation::NativeAtomic => {
                self.rasterize_backward_native
                    .as_ref()
                    .ok_or_else(|| GpuError::Shader {
                        name: "splat_rasterize_backward.wgsl".into(),
                        message: "this adapter has no SHADER_FLOAT32_ATOMIC".into(),
                    })?
            }
        };
        if let Some(bits) = self.poison {
            let fill: Vec<u32> = vec![bits; out.grads.len];
            gpu.queue
                .write_buffer(&out.grads.buffer, 0, bytemuck::cast_slice(&fill));
        }
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        let projected_bytes = (n * PROJ_STRIDE * 4) as u64;
        if projected_bytes > 0 {
            enc.clear_buffer(&out.grad_projected.buffer, 0, Some(projected_bytes));
        }
        raster.record(
            gpu,
            &mut enc,
            (frame.params.tiles_x, frame.params.tiles_y),
            &[
                frame.uniform.as_entire_binding(),
                frame.ranges.binding(),
                frame.tile_values.binding(),
                frame.projected.binding(),
                frame.image.binding(),
                frame.last_entry.binding(),
                grad_image.binding(),
                out.grad_projected.binding(),
            ],
        )?;
        let stride = gaussians.stride();
        for window in record_windows(gpu, gaussians.len, stride) {
            let window_uniform = window.uniform(gpu);
            self.project_backward.record_linear(
                gpu,
                &mut enc,
                window.count,
                &[
                    frame.uniform.as_entire_binding(),
                    window.bind(&gaussians.buffer, stride),
                    window_uniform.as_entire_binding(),
                    out.grad_projected.binding(),
                    frame.tile_counts.binding(),
                    window.bind(&out.grads, stride),
                ],
            )?;
        }
        gpu.queue.submit([enc.finish()]);
        Ok(())
    }
}

/// Caller-owned outputs of a backward pass, sized for a number of Gaussians and reused.
pub struct BackwardBuffers {
    /// `PROJ_STRIDE` floats per Gaussian: dL/d(projected record).
    pub grad_projected: GpuBuffer<f32>,
    /// dL/d(parameters), the Gaussians' flat layout.
    pub grads: GpuBuffer<f32>,
}

impl BackwardBuffers {
    /// Buffers for up to `gaussians` Gaussians whose parameters take `floats` floats.
    pub fn new(gpu: &Gpu, gaussians: usize, floats: usize) -> Result<Self, GpuError> {
        Ok(Self {
            grad_projected: gpu.storage("splat grad projected", gaussians * PROJ_STRIDE)?,
            grads: gpu.storage_large("splat grads", floats)?,
        })
    }
}
