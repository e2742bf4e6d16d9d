//! The options of one render and their WGSL mirror `SplatParams` (the camera is the
//! pipeline's [`ViewGeometry`]).

use bytemuck::{Pod, Zeroable};
use comvs_core::scene::ViewGeometry;

/// Tiles of side `tile` pixels covering a view, (columns, rows).
pub fn tiles(camera: &ViewGeometry, tile: u32) -> (u32, u32) {
    (camera.width.div_ceil(tile), camera.height.div_ceil(tile))
}

/// Tile side on a GPU: 16 x 16 pixels per workgroup, as 3DGS and gsplat.
pub const GPU_TILE: u32 = 16;
/// Tile side on a CPU device (lavapipe): a pixel walks every splat of its tile's list, and
/// with small splats most of a 16 x 16 tile's list misses the pixel. 4 x 4 tiles make the
/// training iteration 2.5x faster on bunny (1.28 s against 3.28 s, `--profile-kernels` of
/// the training benchmark) for more intersections to sort.
pub const CPU_TILE: u32 = 4;

/// The tile side for `gpu` ([`GPU_TILE`], or [`CPU_TILE`] on a CPU device).
pub fn default_tile(gpu: &crate::gpu::Gpu) -> u32 {
    if gpu.is_cpu() { CPU_TILE } else { GPU_TILE }
}

/// Rendering options; `Default` is 3DGS's values plus the planar outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    pub background: [f32; 3],
    /// Render normal, distance and depths (PGSR); off = the standard 3DGS colour-only path.
    pub planar: bool,
    /// Continuous alpha cut-off, alpha = (o g − τ)/(1 − τ), and no early termination: the
    /// render is then a continuous function of the parameters (finite-difference tests).
    pub smooth_cutoff: bool,
    /// Gaussians whose camera depth is below this are culled (3DGS: 0.2).
    pub near: f32,
    /// τ: contributions with o·g below this are skipped (3DGS: 1/255).
    pub alpha_threshold: f32,
    /// Blending stops before the transmittance would fall below this (3DGS: 1e-4).
    pub min_transmittance: f32,
    /// Screen-space low-pass added to the projected covariance (3DGS: 0.3 px²).
    pub low_pass: f32,
    /// Highest SH degree evaluated (the records may hold more: training raises it).
    pub sh_degree: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            background: [0.0; 3],
            planar: true,
            smooth_cutoff: false,
            near: 0.2,
            alpha_threshold: 1.0 / 255.0,
            min_transmittance: 1e-4,
            low_pass: 0.3,
            sh_degree: 3,
        }
    }
}

impl RenderOptions {
    pub fn validate(&self) -> Result<(), String> {
        if self.near.is_nan() || self.near <= 0.0 {
            return Err(format!("near must be > 0, got {}", self.near));
        }
        if !(self.alpha_threshold > 0.0 && self.alpha_threshold < 0.99) {
            return Err(format!(
                "alpha_threshold must be in (0, 0.99), got {}",
                self.alpha_threshold
            ));
        }
        if !(self.min_transmittance >= 0.0 && self.min_transmittance < 1.0) {
            return Err(format!(
                "min_transmittance must be in [0, 1), got {}",
                self.min_transmittance
            ));
        }
        if self.low_pass.is_nan() || self.low_pass < 0.0 {
            return Err(format!("low_pass must be >= 0, got {}", self.low_pass));
        }
        Ok(())
    }
}

/// Mirrors WGSL `CountParams` (shaders/common/tiles.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct CountParams {
    pub n: u32,
    pub tiles_x: u32,
    pub n_tiles: u32,
    pub _pad0: u32,
}
const _: () = assert!(std::mem::size_of::<CountParams>() == 16);

impl CountParams {
    /// A pass over `n` items (Gaussians or intersections) of a render of `camera` in tiles
    /// of side `tile`.
    pub fn new(n: u32, camera: &ViewGeometry, tile: u32) -> Self {
        let (tx, ty) = tiles(camera, tile);
        Self {
            n,
            tiles_x: tx,
            n_tiles: tx * ty,
            _pad0: 0,
        }
    }
}

/// Mirrors WGSL `BoundParams` (shaders/splat_bound_intersections.wgsl): a bounded render's
/// padding pass and where it records the intersection count it needed.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct BoundParams {
    pub n_gaussians: u32,
    pub n_tiles: u32,
    /// Intersection slots the render's buffers hold.
    pub capacity: u32,
    /// Entry of the `needed` buffer this render max-es its count into.
    pub slot: u32,
}
const _: () = assert!(std::mem::size_of::<BoundParams>() == 16);

pub const FLAG_PLANAR: u32 = 1;
pub const FLAG_SMOOTH: u32 = 2;

/// Mirrors WGSL `SplatParams` (shaders/common/splat.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SplatParams {
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub n_gaussians: u32,
    pub sh_coeffs: u32,
    pub flags: u32,
    /// SH coefficients evaluated (≤ `sh_coeffs`), from [`RenderOptions::sh_degree`].
    pub sh_active: u32,
    pub k: [f32; 4],
    pub w2c: [[f32; 4]; 3],
    pub centre: [f32; 4],
    pub background: [f32; 4],
    pub near: f32,
    pub alpha_threshold: f32,
    pub min_transmittance: f32,
    pub low_pass: f32,
    pub limits: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<SplatParams>() == 160);

/// Limits of x/z and y/z in the EWA Jacobian: the image extended by 15 % of its size on each
/// side (3DGS's 1.3 × tan(fov/2)), measured from the real principal point.
pub fn jacobian_limits(camera: &ViewGeometry) -> [f64; 4] {
    let k = &camera.intrinsics;
    let (w, h) = (camera.width as f64, camera.height as f64);
    [
        (-k.cx - 0.15 * w) / k.fx,
        (w - k.cx + 0.15 * w) / k.fx,
        (-k.cy - 0.15 * h) / k.fy,
        (h - k.cy + 0.15 * h) / k.fy,
    ]
}

impl SplatParams {
    pub fn new(
        camera: &ViewGeometry,
        options: &RenderOptions,
        n_gaussians: u32,
        sh_coeffs: u32,
        tile: u32,
    ) -> Self {
        let (tiles_x, tiles_y) = tiles(camera, tile);
        let k = &camera.intrinsics;
        let r = &camera.pose.rotation;
        let t = camera.pose.translation;
        let c = camera.centre();
        let bg = options.background;
        let flags = if options.planar { FLAG_PLANAR } else { 0 }
            | if options.smooth_cutoff {
                FLAG_SMOOTH
            } else {
                0
            };
        Self {
            width: camera.width,
            height: camera.height,
            tiles_x,
            tiles_y,
            n_gaussians,
            sh_coeffs,
            flags,
            sh_active: sh_coeffs.min((options.sh_degree + 1) * (options.sh_degree + 1)),
            k: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            w2c: [0, 1, 2].map(|i| [r[i][0] as f32, r[i][1] as f32, r[i][2] as f32, t[i] as f32]),
            centre: [c[0] as f32, c[1] as f32, c[2] as f32, 0.0],
            background: [bg[0], bg[1], bg[2], 0.0],
            near: options.near,
            alpha_threshold: options.alpha_threshold,
            min_transmittance: options.min_transmittance,
            low_pass: options.low_pass,
            limits: jacobian_limits(camera).map(|v| v as f32),
        }
    }
}
