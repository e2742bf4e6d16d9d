//! Synthetic scenes with exact ground truth shared by the MVS tests.
#![allow(dead_code)]

use comvs_core::geometry::{IDENTITY, Pose};
use comvs_core::options::PatchMatchOptions;
use comvs_core::scene::{Intrinsics, ViewGeometry};
use comvs_core::testing::Rng;
use comvs_worker::gpu::Gpu;
use comvs_worker::mvs::patchmatch::{MvsView, PatchMatch};

pub fn gpu() -> &'static Gpu {
    Gpu::shared().expect("a GPU or lavapipe")
}

/// A camera on the plane z = 0 looking down +z, translated by (x, y).
pub fn camera(x: f64, y: f64, w: u32, h: u32) -> ViewGeometry {
    ViewGeometry {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: 0.9 * w as f64,
            fy: 0.9 * w as f64,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
        },
        pose: Pose {
            rotation: IDENTITY,
            translation: [-x, -y, 0.0],
        },
    }
}

/// Multi-octave value noise on the world plane, in [0, 1].
pub fn texture(seed: u64) -> impl Fn(f64, f64) -> f64 {
    let mut rng = Rng::new(seed);
    let n = 64usize;
    let grid: Vec<f64> = (0..n * n).map(|_| rng.f64()).collect();
    move |x: f64, y: f64| {
        let mut v = 0.0;
        let mut amp = 0.5;
        let mut freq = 12.0;
        for _ in 0..3 {
            let (gx, gy) = (
                (x * freq).rem_euclid(n as f64),
                (y * freq).rem_euclid(n as f64),
            );
            let (x0, y0) = (gx.floor() as usize, gy.floor() as usize);
            let (fx, fy) = (gx - x0 as f64, gy - y0 as f64);
            let at = |i: usize, j: usize| grid[(j % n) * n + (i % n)];
            let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
            let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
            v += amp * (top * (1.0 - fy) + bottom * fy);
            amp *= 0.5;
            freq *= 2.0;
        }
        v / 0.875
    }
}

/// Renders the plane z = depth (world) seen by `view`, 4× supersampled.
pub fn render_plane(view: &ViewGeometry, depth: f64, tex: &dyn Fn(f64, f64) -> f64) -> Vec<u8> {
    let c = view.pose.centre();
    let k = view.intrinsics;
    let mut rgb = Vec::with_capacity((view.width * view.height * 3) as usize);
    for v in 0..view.height {
        for u in 0..view.width {
            let mut acc = 0.0;
            for s in 0..4 {
                let px = u as f64 + 0.25 + 0.5 * (s % 2) as f64;
                let py = v as f64 + 0.25 + 0.5 * (s / 2) as f64;
                let r = k.unproject(px, py);
                acc += tex(c[0] + r[0] * depth, c[1] + r[1] * depth);
            }
            let g = (acc / 4.0 * 255.0).round() as u8;
            rgb.extend([g, g, g]);
        }
    }
    rgb
}

pub fn plane_views(
    pm: &PatchMatch,
    opts: &PatchMatchOptions,
    depth: f64,
    n: usize,
) -> Vec<MvsView> {
    let tex = texture(5);
    let (w, h) = (160, 120);
    let geoms: Vec<ViewGeometry> = (0..n)
        .map(|i| camera(0.3 * i as f64 - 0.3, 0.05 * (i % 2) as f64, w, h))
        .collect();
    (0..n)
        .map(|i| {
            let sources = (0..n).filter(|&j| j != i).collect();
            pm.view_from_pixels(
                i,
                &format!("{i}"),
                geoms[i],
                render_plane(&geoms[i], depth, &tex),
                sources,
                (1.0, 4.0),
                opts,
            )
            .unwrap()
        })
        .collect()
}
