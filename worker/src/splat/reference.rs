//! CPU reference renderer in f64 with the GPU rasterizer's semantics, for tests and tools.
//!
//! It skips the tiles entirely: every pixel blends every Gaussian in depth order. The GPU's
//! tile rectangles cover every pixel where o·g ≥ τ, so both see the same contributions.

use comvs_core::geometry::{self, Mat3, Vec3};

use super::gaussians::{self, LOG_SCALE, MEAN, OPACITY, ROTATION, SH};
use super::render::params::jacobian_limits;
use comvs_core::scene::ViewGeometry;

use super::render::{OUT_STRIDE, RenderOptions, channel};

/// A Gaussian projected into the view (the WGSL `Projection` plus colour).
#[derive(Debug, Clone, Copy)]
pub struct Projected {
    pub mean_cam: Vec3,
    pub mean2d: [f64; 2],
    /// Inverse screen covariance (a, b, c): power = −(a dx² + c dy²)/2 − b dx dy.
    pub conic: [f64; 3],
    pub opacity: f64,
    pub rgb: Vec3,
    pub normal: Vec3,
    pub distance: f64,
}

const SH_C: [f64; 16] = [
    0.282_094_791_773_878_14,
    -0.488_602_511_902_919_9,
    0.488_602_511_902_919_9,
    -0.488_602_511_902_919_9,
    1.092_548_430_592_079_2,
    -1.092_548_430_592_079_2,
    0.315_391_565_252_520_05,
    -1.092_548_430_592_079_2,
    0.546_274_215_296_039_6,
    -0.590_043_589_926_643_5,
    2.890_611_442_640_554,
    -0.457_045_799_464_465_8,
    0.373_176_332_590_115_4,
    -0.457_045_799_464_465_8,
    1.445_305_721_320_277,
    -0.590_043_589_926_643_5,
];

/// The real SH basis (degree ≤ 3) at unit direction `d`, 3DGS's convention.
pub fn sh_basis(d: Vec3) -> [f64; 16] {
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let p = [
        1.0,
        y,
        z,
        x,
        x * y,
        y * z,
        2.0 * zz - xx - yy,
        x * z,
        xx - yy,
        y * (3.0 * xx - yy),
        x * y * z,
        y * (4.0 * zz - xx - yy),
        z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
        x * (4.0 * zz - xx - yy),
        z * (xx - yy),
        x * (xx - 3.0 * yy),
    ];
    std::array::from_fn(|k| SH_C[k] * p[k])
}

fn mat2x3_mul(a: &[[f64; 3]; 2], b: &Mat3) -> [[f64; 3]; 2] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// Projects one Gaussian record (f64 parameters), or `None` where the GPU culls it.
pub fn project(
    record: &[f64],
    sh_degree: u32,
    camera: &ViewGeometry,
    options: &RenderOptions,
) -> Option<Projected> {
    if record.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean = [record[MEAN], record[MEAN + 1], record[MEAN + 2]];
    let q: [f64; 4] = std::array::from_fn(|i| record[ROTATION + i]);
    let qn = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if qn <= 1e-12 {
        return None;
    }
    let rot = geometry::quat_to_rotation(q);
    let scale: Vec3 = std::array::from_fn(|i| record[LOG_SCALE + i].exp());
    let w = &camera.pose.rotation;
    let mc = camera.pose.to_camera(mean);
    if mc[2] < options.near as f64 {
        return None;
    }
    // Σ = R S² Rᵀ.
    let sigma: Mat3 = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            (0..3)
                .map(|k| rot[i][k] * scale[k] * scale[k] * rot[j][k])
                .sum()
        })
    });
    let k = &camera.intrinsics;
    let lim = jacobian_limits(camera);
    let (z, rx, ry) = (mc[2], mc[0] / mc[2], mc[1] / mc[2]);
    let tx = rx.clamp(lim[0], lim[1]);
    let ty = ry.clamp(lim[2], lim[3]);
    let j = [
        [k.fx / z, 0.0, -k.fx * tx / z],
        [0.0, k.fy / z, -k.fy * ty / z],
    ];
    let t = mat2x3_mul(&j, w);
    let ts = mat2x3_mul(&t, &sigma);
    let cov = |a: usize, b: usize| (0..3).map(|m| ts[a][m] * t[b][m]).sum::<f64>();
    let lp = options.low_pass as f64;
    let (cxx, cxy, cyy) = (cov(0, 0) + lp, cov(0, 1), cov(1, 1) + lp);
    let det = cxx * cyy - cxy * cxy;
    if det <= 0.0 {
        return None;
    }
    let opacity = 1.0 / (1.0 + (-record[OPACITY]).exp());
    if opacity < options.alpha_threshold as f64 {
        return None;
    }
    let dir = geometry::normalize(geometry::sub(mean, camera.centre()));
    let basis = sh_basis(dir);
    let mut rgb = [0.5; 3];
    for (kk, b) in basis
        .iter()
        .enumerate()
        .take(gaussians::sh_coeffs(sh_degree.min(options.sh_degree)))
    {
        for c in 0..3 {
            rgb[c] += b * record[SH + 3 * kk + c];
        }
    }
    let rgb = rgb.map(|v| v.max(0.0));
    // Shortest axis, first on ties (WGSL shortest_axis).
    let mut axis = 0;
    if scale[1] < scale[0] {
        axis = 1;
    }
    if scale[2] < scale[axis] {
        axis = 2;
    }
    let nw = [rot[0][axis], rot[1][axis], rot[2][axis]];
    let mut n = geometry::mat_vec(w, nw);
    if geometry::dot(n, mc) > 0.0 {
        n = geometry::scale(n, -1.0);
    }
    Some(Projected {
        mean_cam: mc,
        mean2d: [k.fx * rx + k.cx, k.fy * ry + k.cy],
        conic: [cyy / det, -cxy / det, cxx / det],
        opacity,
        rgb,
        normal: n,
        distance: -geometry::dot(n, mc),
    })
}

/// Alpha after the cut-off, 0 where skipped (WGSL `cut_alpha`).
fn cut_alpha(og: f64, options: &RenderOptions) -> f64 {
    let tau = options.alpha_threshold as f64;
    if og < tau {
        return 0.0;
    }
    let a = if options.smooth_cutoff {
        (og - tau) / (1.0 - tau)
    } else {
        og
    };
    a.min(0.99)
}

/// Renders f64 Gaussian records (`gaussians::stride(sh_degree)` values each): `OUT_STRIDE`
/// values per pixel, the GPU frame's layout.
pub fn render(
    data: &[f64],
    sh_degree: u32,
    camera: &ViewGeometry,
    options: &RenderOptions,
) -> Vec<f64> {
    let stride = gaussians::stride(sh_degree);
    let mut splats: Vec<Projected> = data
        .chunks_exact(stride)
        .filter_map(|r| project(r, sh_degree, camera, options))
        .collect();
    // Stable, like the GPU's radix sort of the depth bits.
    splats.sort_by(|a, b| a.mean_cam[2].total_cmp(&b.mean_cam[2]));
    blend(&splats, camera, options)
}

/// Blends projected Gaussians already in depth order: `OUT_STRIDE` values per pixel.
pub fn blend(splats: &[Projected], camera: &ViewGeometry, options: &RenderOptions) -> Vec<f64> {
    let k = &camera.intrinsics;
    let bg = options.background.map(|v| v as f64);
    let mut out = vec![0.0; camera.pixels() * OUT_STRIDE];
    for v in 0..camera.height {
        for u in 0..camera.width {
            let (px, py) = (u as f64 + 0.5, v as f64 + 0.5);
            let mut t = 1.0;
            let mut acc = [0.0f64; 8]; // rgb, normal, distance, expected depth
            let mut median = 0.0;
            let mut median_found = false;
            for s in splats {
                let (dx, dy) = (px - s.mean2d[0], py - s.mean2d[1]);
                let [a, b, c] = s.conic;
                let power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy;
                let alpha = cut_alpha(s.opacity * power.exp(), options);
                if alpha <= 0.0 {
                    continue;
                }
                let next = t * (1.0 - alpha);
                if !options.smooth_cutoff && next < options.min_transmittance as f64 {
                    break;
                }
                let wgt = alpha * t;
                let f = [
                    s.rgb[0],
                    s.rgb[1],
                    s.rgb[2],
                    s.normal[0],
                    s.normal[1],
                    s.normal[2],
                    s.distance,
                    s.mean_cam[2],
                ];
                let used = if options.planar { 8 } else { 3 };
                for ch in 0..used {
                    acc[ch] += wgt * f[ch];
                }
                if options.planar && !median_found && next < 0.5 {
                    median = s.mean_cam[2];
                    median_found = true;
                }
                t = next;
            }
            let o = &mut out[(v as usize * camera.width as usize + u as usize) * OUT_STRIDE..]
                [..OUT_STRIDE];
            for ch in 0..3 {
                o[channel::RGB + ch] = acc[ch] + t * bg[ch];
                o[channel::NORMAL + ch] = acc[3 + ch];
            }
            o[channel::ALPHA] = 1.0 - t;
            o[channel::DISTANCE] = acc[6];
            let r = k.unproject(px, py);
            let den = -geometry::dot([acc[3], acc[4], acc[5]], r);
            o[channel::DEPTH] = if den > DEPTH_MIN_DENOMINATOR {
                acc[6] / den
            } else {
                0.0
            };
            o[channel::EXPECTED_DEPTH] = acc[7];
            o[channel::MEDIAN_DEPTH] = median;
            o[channel::TRANSMITTANCE] = t;
        }
    }
    out
}

/// Screen-space statistics of each Gaussian of `data` under the per-pixel upstream gradient
/// `upstream` (`OUT_STRIDE` values a pixel), from central differences of each pixel's blend
/// in its mean2d: `[Σ_p ∂L_p/∂u, Σ_p ∂L_p/∂v, Σ_p |∂L_p/∂u|, Σ_p |∂L_p/∂v|]`, what the
/// backward's gradient records hold in slots 0–1 and 14–15 (zeros for a culled Gaussian).
pub fn screen_gradients(
    data: &[f64],
    sh_degree: u32,
    camera: &ViewGeometry,
    options: &RenderOptions,
    upstream: &[f32],
) -> Vec<[f64; 4]> {
    let stride = gaussians::stride(sh_degree);
    let projected: Vec<Option<Projected>> = data
        .chunks_exact(stride)
        .map(|r| project(r, sh_degree, camera, options))
        .collect();
    let mut order: Vec<usize> = (0..projected.len())
        .filter(|&i| projected[i].is_some())
        .collect();
    order.sort_by(|&a, &b| {
        let z = |i: usize| projected[i].map_or(0.0, |p| p.mean_cam[2]);
        z(a).total_cmp(&z(b))
    });
    let sorted = |moved: Option<(usize, usize, f64)>| -> Vec<Projected> {
        order
            .iter()
            .map(|&i| {
                let mut p = projected[i].expect("visible");
                if let Some((j, axis, by)) = moved
                    && j == i
                {
                    p.mean2d[axis] += by;
                }
                p
            })
            .collect()
    };
    let h = 1e-6;
    let mut out = vec![[0.0; 4]; projected.len()];
    for &i in &order {
        for axis in 0..2 {
            let plus = blend(&sorted(Some((i, axis, h))), camera, options);
            let minus = blend(&sorted(Some((i, axis, -h))), camera, options);
            for (p, up) in upstream.chunks_exact(OUT_STRIDE).enumerate() {
                let o = p * OUT_STRIDE;
                let g: f64 = (0..OUT_STRIDE)
                    .map(|c| up[c] as f64 * (plus[o + c] - minus[o + c]))
                    .sum::<f64>()
                    / (2.0 * h);
                out[i][axis] += g;
                out[i][2 + axis] += g.abs();
            }
        }
    }
    out
}

/// WGSL `DEPTH_MIN_DENOMINATOR`.
pub const DEPTH_MIN_DENOMINATOR: f64 = 1e-6;
