//! The refinement's per-pixel work on the GPU: the mesh's depth rendering per view
//! (`shaders/refine_raster.wgsl`, twin of [`super::raster::rasterize`]) and each pair's
//! lookup (`shaders/refine_lookup.wgsl`, twin of [`super::photo::lookup`]): every reference
//! pixel lifted onto the mesh and looked up in the source view. The window sums and the
//! vertex gradient stay on the CPU ([`super::photo::pair_term_from`]).

use bytemuck::{Pod, Zeroable};
use comvs_core::geometry::{Vec3, mat_mul, mat_vec, transpose};

use comvs_core::scene::ViewGeometry;

use super::photo::{Level, Lookup, PhotoParams};
use super::raster::{NEAR, NO_FACE, Raster, to_camera};
use crate::gpu::{Gpu, GpuError, Kernel};

/// Both kernels, compiled once per refinement.
pub struct RefineKernels {
    pub raster: RasterKernel,
    pub lookup: LookupKernel,
}

impl RefineKernels {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            raster: RasterKernel::new(gpu)?,
            lookup: LookupKernel::new(gpu)?,
        })
    }
}

/// Mirrors WGSL `RasterParams` (shaders/refine_raster.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct RasterParams {
    /// fx, fy, cx, cy.
    pub k: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub triangles: u32,
    /// 0: the depth pass, 1: the face pass.
    pub pass_face: u32,
    pub near: f32,
    pub pad0: f32,
    pub pad1: f32,
    pub pad2: f32,
}
const _: () = assert!(std::mem::size_of::<RasterParams>() == 48);

/// `shaders/refine_raster.wgsl`.
pub struct RasterKernel {
    kernel: Kernel,
}

impl RasterKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "refine_raster.wgsl")?.expect_workgroup(64)?,
        })
    }

    /// Renders `triangles` (vertices in `view`'s camera frame) into `view`'s pixels.
    pub fn rasterize(
        &self,
        gpu: &Gpu,
        view: &ViewGeometry,
        camera: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<Raster, GpuError> {
        let n = view.pixels();
        let none = Raster {
            width: view.width,
            height: view.height,
            face: vec![NO_FACE; n],
            depth: vec![0.0; n],
        };
        if triangles.is_empty() || n == 0 {
            return Ok(none);
        }
        let cam: Vec<[f32; 4]> = camera
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32, 0.0])
            .collect();
        let tris: Vec<u32> = triangles.iter().flatten().copied().collect();
        let vertices = gpu.upload("refine raster vertices", &cam)?;
        let tri_buf = gpu.upload("refine raster triangles", &tris)?;
        let depth = gpu.upload("refine raster depth", &vec![f32::INFINITY.to_bits(); n])?;
        let faces = gpu.upload("refine raster faces", &none.face)?;
        let k = view.intrinsics;
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        for pass_face in [0, 1] {
            let uniform = gpu.uniform(
                "refine raster params",
                &RasterParams {
                    k: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
                    width: view.width,
                    height: view.height,
                    triangles: triangles.len() as u32,
                    pass_face,
                    near: NEAR as f32,
                    pad0: 0.0,
                    pad1: 0.0,
                    pad2: 0.0,
                },
            );
            self.kernel.record_linear(
                gpu,
                &mut encoder,
                triangles.len() as u32,
                &[
                    uniform.as_entire_binding(),
                    vertices.binding(),
                    tri_buf.binding(),
                    depth.binding(),
                    faces.binding(),
                ],
            )?;
        }
        gpu.queue.submit([encoder.finish()]);
        let face = gpu.read_back(&faces)?;
        let depth = gpu
            .read_back(&depth)?
            .into_iter()
            .map(|b| {
                let z = f32::from_bits(b);
                if z.is_finite() { z } else { 0.0 }
            })
            .collect();
        Ok(Raster {
            width: view.width,
            height: view.height,
            face,
            depth,
        })
    }
}

/// Mirrors WGSL `LookupParams` (shaders/refine_lookup.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct LookupParams {
    /// fx, fy, cx, cy.
    pub reference_k: [f32; 4],
    pub source_k: [f32; 4],
    /// Rows of R = R_source · R_referenceᵀ, the fourth entry t = t_source − R · t_reference.
    pub r0: [f32; 4],
    pub r1: [f32; 4],
    pub r2: [f32; 4],
    pub reference_width: u32,
    pub reference_height: u32,
    pub source_width: u32,
    pub source_height: u32,
    pub occlusion_tolerance: f32,
    pub near: f32,
    pub pad0: f32,
    pub pad1: f32,
}
const _: () = assert!(std::mem::size_of::<LookupParams>() == 112);

/// `shaders/refine_lookup.wgsl`.
pub struct LookupKernel {
    kernel: Kernel,
}

impl LookupKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "refine_lookup.wgsl")?,
        })
    }

    /// The lookup of pair (`reference`, `source`) for the mesh at `positions`.
    pub fn lookup(
        &self,
        gpu: &Gpu,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        reference: Level,
        source: Level,
        params: &PhotoParams,
    ) -> Result<Lookup, GpuError> {
        let (w, h) = (reference.view.width, reference.view.height);
        let n = (w * h) as usize;
        let (sw, sh) = (source.view.width, source.view.height);
        if sw < 2 || sh < 2 || triangles.is_empty() {
            return Ok(Lookup::empty(n));
        }
        let cam: Vec<[f32; 4]> = to_camera(reference.view, positions)
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32, 0.0])
            .collect();
        let tris: Vec<u32> = triangles.iter().flatten().copied().collect();
        let (ri, ti) = (
            reference.view.pose.rotation,
            reference.view.pose.translation,
        );
        let (rj, tj) = (source.view.pose.rotation, source.view.pose.translation);
        let r = mat_mul(&rj, &transpose(&ri));
        let rt = mat_vec(&r, ti);
        let t = [tj[0] - rt[0], tj[1] - rt[1], tj[2] - rt[2]];
        let row = |k: usize| [r[k][0] as f32, r[k][1] as f32, r[k][2] as f32, t[k] as f32];
        let k = |g: &comvs_core::scene::ViewGeometry| {
            let k = g.intrinsics;
            [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
        };
        let uniform = gpu.uniform(
            "refine lookup params",
            &LookupParams {
                reference_k: k(reference.view),
                source_k: k(source.view),
                r0: row(0),
                r1: row(1),
                r2: row(2),
                reference_width: w,
                reference_height: h,
                source_width: sw,
                source_height: sh,
                occlusion_tolerance: params.occlusion_tolerance as f32,
                near: NEAR as f32,
                pad0: 0.0,
                pad1: 0.0,
            },
        );
        let faces = gpu.upload("refine faces", &reference.raster.face)?;
        let vertices = gpu.upload("refine vertices", &cam)?;
        let triangles = gpu.upload("refine triangles", &tris)?;
        let depth = gpu.upload("refine source depth", &source.raster.depth)?;
        let grey = gpu.upload("refine source grey", source.grey)?;
        let out = gpu.storage::<[f32; 4]>("refine lookups", 2 * n)?;
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        self.kernel.record_image(
            gpu,
            &mut encoder,
            (w, h),
            &[
                uniform.as_entire_binding(),
                faces.binding(),
                vertices.binding(),
                triangles.binding(),
                depth.binding(),
                grey.binding(),
                out.binding(),
            ],
        )?;
        gpu.queue.submit([encoder.finish()]);
        let raw = gpu.read_back(&out)?;
        let mut l = Lookup::empty(n);
        for i in 0..n {
            let (p, b) = (raw[2 * i], raw[2 * i + 1]);
            if p[0] == 0.0 {
                continue;
            }
            l.valid[i] = 1.0;
            l.b[i] = p[1] as f64;
            l.db_dz[i] = p[2] as f64;
            l.depth[i] = p[3] as f64;
            l.bary[i] = [b[0] as f64, b[1] as f64, b[2] as f64];
        }
        Ok(l)
    }
}

#[cfg(test)]
mod tests {
    use super::super::photo::tests::{camera, grid, render_plane};
    use super::super::photo::{lookup, pair_term_from};
    use super::super::raster::rasterize;
    use super::super::raster::tests::random_triangles;
    use super::*;
    use comvs_core::geometry::Pose;

    fn gpu() -> &'static Gpu {
        Gpu::shared().expect("a GPU or lavapipe (apt-get install mesa-vulkan-drivers)")
    }

    /// GPU (f32) against the CPU twin (f64) on seeded bumpy planes, small and odd sizes
    /// included, a source camera turned as well as moved.
    /// GPU (f32) against the CPU twin (f64) on seeded random triangles, awkward sizes and
    /// more triangles than one workgroup included.
    #[test]
    fn the_raster_kernel_matches_its_cpu_twin() {
        let gpu = gpu();
        let kernel = RasterKernel::new(gpu).unwrap();
        let mut rng = comvs_core::random::Rng::new(9);
        for (w, h, n) in [(1, 1, 3), (7, 5, 1), (24, 17, 12), (65, 40, 150)] {
            let v = camera(w, h, [0.0, 0.0, 0.0]);
            let (mut cam, mut tris) = random_triangles(&mut rng, n);
            // One triangle behind the camera: skipped by both.
            cam.extend([[0.0, 0.0, -1.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]);
            tris.push([3 * n, 3 * n + 1, 3 * n + 2]);
            let cpu = rasterize(&v, &cam, &tris);
            let got = kernel.rasterize(gpu, &v, &cam, &tris).unwrap();
            let pixels = (w * h) as usize;
            let mut differ = 0;
            for i in 0..pixels {
                if cpu.face[i] != got.face[i] {
                    differ += 1; // an edge or a depth tie, in f32 vs f64
                    continue;
                }
                let (a, b) = (cpu.depth[i], got.depth[i]);
                assert!(
                    (a - b).abs() <= 1e-4 * a.max(1e-6),
                    "{w}x{h} pixel {i}: {a} vs {b}"
                );
            }
            assert!(differ * 50 <= pixels.max(50), "{w}x{h}: {differ} differ");
            assert_eq!(cpu.covered() > 0, got.covered() > 0);
        }
        // Nothing to draw.
        let v = camera(4, 3, [0.0, 0.0, 0.0]);
        assert_eq!(kernel.rasterize(gpu, &v, &[], &[]).unwrap().covered(), 0);
    }

    #[test]
    fn the_lookup_kernel_matches_its_cpu_twin() {
        let gpu = gpu();
        let kernel = LookupKernel::new(gpu).unwrap();
        let mut rng = comvs_core::random::Rng::new(21);
        let params = PhotoParams {
            window_radius: 2,
            min_variance: 1e-5,
            occlusion_tolerance: 0.02,
        };
        for (w, h, n) in [(1, 1, 3), (7, 5, 4), (48, 40, 6), (65, 33, 9)] {
            let reference = camera(w, h, [0.0, 0.0, 0.0]);
            let mut source = camera(w + 3, h + 1, [0.3, -0.1, 0.05]);
            // A small turn about y.
            let (c, s) = (0.05f64.cos(), 0.05f64.sin());
            source.pose = Pose {
                rotation: [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]],
                translation: source.pose.translation,
            };
            let grey_i = render_plane(&reference, 3.0);
            let grey_j = render_plane(&source, 3.0);
            let bumps: Vec<f64> = (0..n * n).map(|_| (rng.f64() - 0.5) * 0.3).collect();
            let (positions, triangles) = grid(n, 1.6, 3.0, |i, j| bumps[j * n + i]);
            let ri = rasterize(&reference, &to_camera(&reference, &positions), &triangles);
            let rj = rasterize(&source, &to_camera(&source, &positions), &triangles);
            let li = Level {
                view: &reference,
                grey: &grey_i,
                raster: &ri,
            };
            let lj = Level {
                view: &source,
                grey: &grey_j,
                raster: &rj,
            };
            let cpu = lookup(&positions, &triangles, li, lj, &params);
            let got = kernel
                .lookup(gpu, &positions, &triangles, li, lj, &params)
                .unwrap();
            let pixels = (w * h) as usize;
            let mut disagree = 0;
            let scale = cpu.db_dz.iter().fold(1e-9f64, |m, v| m.max(v.abs()));
            for i in 0..pixels {
                if cpu.valid[i] != got.valid[i] {
                    disagree += 1; // on a bound or tolerance edge, in f32 vs f64
                    continue;
                }
                if cpu.valid[i] == 0.0 {
                    continue;
                }
                let at = format!("{w}x{h} pixel {i}");
                assert!((cpu.b[i] - got.b[i]).abs() < 1e-4, "{at}: b");
                assert!(
                    (cpu.db_dz[i] - got.db_dz[i]).abs() < 2e-3 * scale,
                    "{at}: db/dz"
                );
                assert!(
                    (cpu.depth[i] - got.depth[i]).abs() < 1e-5 * cpu.depth[i],
                    "{at}: z"
                );
                for k in 0..3 {
                    assert!((cpu.bary[i][k] - got.bary[i][k]).abs() < 1e-4, "{at}: b{k}");
                }
            }
            assert!(
                disagree * 100 <= pixels.max(100),
                "{w}x{h}: {disagree} differ"
            );
            // The energy from either lookup agrees.
            let e_cpu = pair_term_from(&cpu, &positions, &triangles, li, &params, None);
            let e_gpu = pair_term_from(&got, &positions, &triangles, li, &params, None);
            assert!(
                (e_cpu.energy - e_gpu.energy).abs() <= 1e-3 * e_cpu.energy.max(1.0),
                "{w}x{h}: {e_cpu:?} vs {e_gpu:?}"
            );
        }
    }
}
