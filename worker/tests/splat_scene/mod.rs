//! Seeded random scenes for the rasterizer tests: a small off-centre pinhole camera and
//! Gaussians in front of it.
#![allow(dead_code)]

use comvs_core::geometry::{Pose, quat_to_rotation};
use comvs_core::scene::Intrinsics;
use comvs_core::scene::ViewGeometry;
use comvs_core::testing::Rng;
use comvs_worker::gpu::Gpu;
use comvs_worker::splat::Gaussians;

pub fn gpu() -> &'static Gpu {
    Gpu::shared().expect("a GPU or lavapipe (apt-get install mesa-vulkan-drivers)")
}

/// 64×48 with the principal point well away from the image centre, and a rotated pose.
pub fn camera() -> ViewGeometry {
    camera_sized(64, 48)
}

pub fn camera_sized(width: u32, height: u32) -> ViewGeometry {
    let s = width as f64 / 64.0;
    ViewGeometry {
        width,
        height,
        intrinsics: Intrinsics {
            fx: 58.0 * s,
            fy: 61.0 * s,
            cx: 27.3 * s,
            cy: 26.9 * s,
        },
        pose: Pose {
            rotation: quat_to_rotation([0.98, 0.08, -0.12, 0.05]),
            translation: [0.2, -0.1, 0.3],
        },
    }
}

pub fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.f64()
}

/// `n` Gaussians whose means project inside (or a little outside) the image at depths 2–5,
/// scales 0.03–0.25, opacities 0.27–0.88, SH coefficients up to `sh_degree`.
pub fn scene(rng: &mut Rng, camera: &ViewGeometry, n: usize, sh_degree: u32) -> Gaussians {
    let mut g = Gaussians::new(sh_degree);
    let k = camera.intrinsics;
    let rt = comvs_core::geometry::transpose(&camera.pose.rotation);
    for _ in 0..n {
        let u = uniform(rng, -8.0, camera.width as f64 + 8.0);
        let v = uniform(rng, -8.0, camera.height as f64 + 8.0);
        let z = uniform(rng, 2.0, 5.0);
        let pc = [(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z];
        // World point: R^T (pc - t).
        let d = comvs_core::geometry::sub(pc, camera.pose.translation);
        let pw = comvs_core::geometry::mat_vec(&rt, d);
        let q: [f32; 4] = std::array::from_fn(|_| uniform(rng, -1.0, 1.0) as f32);
        let s: [f32; 3] = std::array::from_fn(|_| uniform(rng, 0.03, 0.25).ln() as f32);
        let rgb: [f32; 3] = std::array::from_fn(|_| uniform(rng, 0.1, 0.9) as f32);
        g.push(
            pw.map(|c| c as f32),
            q,
            s,
            uniform(rng, -1.0, 2.0) as f32,
            rgb,
        );
        let stride = g.stride();
        let i = g.len() - 1;
        for c in (comvs_worker::splat::gaussians::SH + 3)..stride {
            g.record_mut(i)[c] = uniform(rng, -0.15, 0.15) as f32;
        }
    }
    g
}

pub fn to_f64(g: &Gaussians) -> Vec<f64> {
    g.data.iter().map(|&v| v as f64).collect()
}
