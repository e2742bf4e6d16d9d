//! CPU references of the image-space losses in f64, the twins of the loss kernels. Each
//! returns the loss value and its gradient with respect to the rendered outputs it reads;
//! the tests check the gradients against finite differences of the values, then the kernels
//! against these.
//!
//! Images are row-major; `rgb` has 3 values per pixel, `depth` and `mask` one, normals 3.

use comvs_core::geometry::cross;
use comvs_core::scene::ViewGeometry;

/// Side and σ of the SSIM window (3DGS, PGSR: an 11×11 Gaussian with σ = 1.5).
pub const SSIM_WINDOW: usize = 11;
pub const SSIM_SIGMA: f64 = 1.5;
/// SSIM's stabilisers for intensities in [0, 1]: (0.01)² and (0.03)².
pub const SSIM_C1: f64 = 1e-4;
pub const SSIM_C2: f64 = 9e-4;

/// −1, 0 or 1 (WGSL's `sign`: 0 at 0, where `f64::signum` gives 1).
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The normalised 1-D Gaussian of the SSIM window (the 2-D window is its outer product).
pub fn ssim_weights() -> [f64; SSIM_WINDOW] {
    let r = (SSIM_WINDOW / 2) as f64;
    let w: [f64; SSIM_WINDOW] = std::array::from_fn(|k| {
        let d = k as f64 - r;
        (-d * d / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp()
    });
    let s: f64 = w.iter().sum();
    w.map(|v| v / s)
}

/// The render (over black) composited over the background: C = c + (1 − alpha)·bg.
pub fn composite(rgb: &[f64], alpha: &[f64], bg: [f64; 3]) -> Vec<f64> {
    (0..rgb.len())
        .map(|i| rgb[i] + (1.0 - alpha[i / 3]) * bg[i % 3])
        .collect()
}

/// The chain rule through [`composite`]: from dL/dC, (dL/d rgb, dL/d alpha, dL/d bg).
pub fn composite_backward(
    grad: &[f64],
    alpha: &[f64],
    bg: [f64; 3],
) -> (Vec<f64>, Vec<f64>, [f64; 3]) {
    let mut g_alpha = vec![0.0; alpha.len()];
    let mut g_bg = [0.0; 3];
    for (i, g) in grad.iter().enumerate() {
        g_alpha[i / 3] -= g * bg[i % 3];
        g_bg[i % 3] += (1.0 - alpha[i / 3]) * g;
    }
    (grad.to_vec(), g_alpha, g_bg)
}

/// The mean SSIM of `render` against `target` over pixels and channels (as [`rgb_loss`]
/// computes it, without the gradient): the held-out metric.
pub fn ssim(render: &[f64], target: &[f64], w: usize, h: usize) -> f64 {
    let g1 = ssim_weights();
    let r = (SSIM_WINDOW / 2) as isize;
    let mut total = 0.0;
    for y in 0..h as isize {
        for x in 0..w as isize {
            let mut m = [[0.0f64; 5]; 3];
            for dy in -r..=r {
                let yy = y + dy;
                if yy < 0 || yy >= h as isize {
                    continue;
                }
                for dx in -r..=r {
                    let xx = x + dx;
                    if xx < 0 || xx >= w as isize {
                        continue;
                    }
                    let wt = g1[(dy + r) as usize] * g1[(dx + r) as usize];
                    let i = (yy as usize * w + xx as usize) * 3;
                    for c in 0..3 {
                        let (a, b) = (render[i + c], target[i + c]);
                        let s = &mut m[c];
                        s[0] += wt * a;
                        s[1] += wt * b;
                        s[2] += wt * a * a;
                        s[3] += wt * b * b;
                        s[4] += wt * a * b;
                    }
                }
            }
            for s in m {
                let (mx, my) = (s[0], s[1]);
                let (vx, vy, cxy) = (s[2] - mx * mx, s[3] - my * my, s[4] - mx * my);
                total += (2.0 * mx * my + SSIM_C1) * (2.0 * cxy + SSIM_C2)
                    / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2));
            }
        }
    }
    total / (w * h * 3) as f64
}

/// PSNR in dB of `render` against `target` (values in [0, 1]).
pub fn psnr(render: &[f64], target: &[f64]) -> f64 {
    let mse = render
        .iter()
        .zip(target)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        / render.len().max(1) as f64;
    10.0 * (1.0 / mse.max(1e-20)).log10()
}

/// L_rgb = (1 − λ)·L1 + λ·(1 − SSIM) of `render` against `target` (both RGB, `w × h`), the
/// means over all pixels and channels; SSIM over the window with zero padding at the image
/// edges (as a convolution with `padding = 5` computes it). Returns (loss, dL/d render).
pub fn rgb_loss(render: &[f64], target: &[f64], w: usize, h: usize, dssim: f64) -> (f64, Vec<f64>) {
    let n = (w * h * 3) as f64;
    let g1 = ssim_weights();
    let r = (SSIM_WINDOW / 2) as isize;
    let at = |img: &[f64], x: isize, y: isize, c: usize| -> f64 {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            0.0
        } else {
            img[(y as usize * w + x as usize) * 3 + c]
        }
    };
    let mut loss = 0.0;
    let mut grad = vec![0.0; w * h * 3];
    // Per pixel and channel: SSIM and the coefficients (a, b, c) of its gradient,
    // dS(q)/dx(p) = w(p − q)·(a(q) + b(q)·x(p) + c(q)·y(p)).
    let mut coeff = vec![[0.0; 3]; w * h * 3];
    for y in 0..h as isize {
        for x in 0..w as isize {
            for c in 0..3 {
                let (mut mx, mut my, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for dy in -r..=r {
                    for dx in -r..=r {
                        let wt = g1[(dy + r) as usize] * g1[(dx + r) as usize];
                        let a = at(render, x + dx, y + dy, c);
                        let b = at(target, x + dx, y + dy, c);
                        mx += wt * a;
                        my += wt * b;
                        sxx += wt * a * a;
                        syy += wt * b * b;
                        sxy += wt * a * b;
                    }
                }
                let (vx, vy, cxy) = (sxx - mx * mx, syy - my * my, sxy - mx * my);
                let a1 = 2.0 * mx * my + SSIM_C1;
                let a2 = 2.0 * cxy + SSIM_C2;
                let b1 = mx * mx + my * my + SSIM_C1;
                let b2 = vx + vy + SSIM_C2;
                let s = a1 * a2 / (b1 * b2);
                let d_mx = 2.0 * my * a2 / (b1 * b2) - s * 2.0 * mx / b1;
                let d_vx = -s / b2;
                let d_cxy = 2.0 * a1 / (b1 * b2);
                let i = (y as usize * w + x as usize) * 3 + c;
                coeff[i] = [d_mx - 2.0 * d_vx * mx - d_cxy * my, 2.0 * d_vx, d_cxy];
                let diff = render[i] - target[i];
                loss += ((1.0 - dssim) * diff.abs() + dssim * (1.0 - s)) / n;
                grad[i] += (1.0 - dssim) * sign(diff) / n;
            }
        }
    }
    for y in 0..h as isize {
        for x in 0..w as isize {
            for c in 0..3 {
                let i = (y as usize * w + x as usize) * 3 + c;
                let mut g = 0.0;
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (qx, qy) = (x + dx, y + dy);
                        if qx < 0 || qy < 0 || qx >= w as isize || qy >= h as isize {
                            continue;
                        }
                        let wt = g1[(dy + r) as usize] * g1[(dx + r) as usize];
                        let k = coeff[(qy as usize * w + qx as usize) * 3 + c];
                        g += wt * (k[0] + k[1] * render[i] + k[2] * target[i]);
                    }
                }
                grad[i] -= dssim * g / n;
            }
        }
    }
    (loss, grad)
}

/// L_pm: |depth − target| summed over the pixels where `valid` and the rendered depth is
/// positive, divided by the number of valid target pixels (the PatchMatch target after
/// confidence and consistency filtering). Outliers need no extra care here: the target keeps
/// only confident, multi-view consistent pixels.
pub fn depth_loss(depth: &[f64], target: &[f64], valid: &[bool]) -> (f64, Vec<f64>) {
    let n = valid.iter().filter(|&&v| v).count().max(1) as f64;
    let used: Vec<usize> = (0..depth.len())
        .filter(|&i| valid[i] && depth[i] > 0.0)
        .collect();
    let mut grad = vec![0.0; depth.len()];
    let mut loss = 0.0;
    for &i in &used {
        let d = depth[i] - target[i];
        loss += d.abs() / n;
        grad[i] = sign(d) / n;
    }
    (loss, grad)
}

/// The edge-aware weight of L_dn at each pixel: (1 − |∇I|)², |∇I| the mean over the colour
/// channels of the target's central-difference gradient magnitude, clamped to [0, 1] (PGSR:
/// flat image regions are expected to be flat surfaces; edges may fold).
pub fn edge_weights(target: &[f64], w: usize, h: usize) -> Vec<f64> {
    let mut out = vec![0.0; w * h];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let mut g = 0.0;
            for c in 0..3 {
                let px = |xx: usize, yy: usize| target[(yy * w + xx) * 3 + c];
                let gx = (px(x + 1, y) - px(x - 1, y)) * 0.5;
                let gy = (px(x, y + 1) - px(x, y - 1)) * 0.5;
                g += (gx * gx + gy * gy).sqrt() / 3.0;
            }
            out[y * w + x] = (1.0 - g.clamp(0.0, 1.0)).powi(2);
        }
    }
    out
}

/// The camera ray K⁻¹[u + 0.5, v + 0.5, 1] of a pixel.
pub fn pixel_ray(camera: &ViewGeometry, x: usize, y: usize) -> [f64; 3] {
    let k = &camera.intrinsics;
    [
        (x as f64 + 0.5 - k.cx) / k.fx,
        (y as f64 + 0.5 - k.cy) / k.fy,
        1.0,
    ]
}

/// L_dn: the mean over interior pixels of weight·‖N − N_d‖₁, N the rendered normal and N_d
/// the normal of the rendered depth map: with P = depth·ray, N_d = normalize((P(y+1) −
/// P(y−1)) × (P(x+1) − P(x−1))), which faces the camera for a surface seen from the front. A
/// pixel counts when it and its 4 neighbours have depth > 0. Returns (loss, dL/d depth,
/// dL/d normal).
pub fn depth_normal_loss(
    depth: &[f64],
    normal: &[f64],
    weights: &[f64],
    camera: &ViewGeometry,
) -> (f64, Vec<f64>, Vec<f64>) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let n = ((w.saturating_sub(2)) * (h.saturating_sub(2))).max(1) as f64;
    let mut loss = 0.0;
    let mut g_depth = vec![0.0; w * h];
    let mut g_normal = vec![0.0; w * h * 3];
    let point = |x: usize, y: usize| pixel_ray(camera, x, y).map(|c| c * depth[y * w + x]);
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let i = y * w + x;
            let stencil = [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)];
            if depth[i] <= 0.0 || stencil.iter().any(|&(sx, sy)| depth[sy * w + sx] <= 0.0) {
                continue;
            }
            let a: [f64; 3] = std::array::from_fn(|k| point(x + 1, y)[k] - point(x - 1, y)[k]);
            let b: [f64; 3] = std::array::from_fn(|k| point(x, y + 1)[k] - point(x, y - 1)[k]);
            let c = cross(b, a);
            let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            if len <= 1e-20 {
                continue;
            }
            let nd = c.map(|v| v / len);
            let wt = weights[i];
            let mut g_nd = [0.0; 3];
            for k in 0..3 {
                let d = normal[3 * i + k] - nd[k];
                loss += wt * d.abs() / n;
                g_normal[3 * i + k] += wt * sign(d) / n;
                g_nd[k] = -wt * sign(d) / n;
            }
            // N_d = c/|c|: dL/dc = (g − N_d (N_d·g)) / |c|.
            let dot = nd[0] * g_nd[0] + nd[1] * g_nd[1] + nd[2] * g_nd[2];
            let g_c: [f64; 3] = std::array::from_fn(|k| (g_nd[k] - nd[k] * dot) / len);
            // c = b × a: dL/db = a × g_c, dL/da = g_c × b.
            let g_a = cross(g_c, b);
            let g_b = cross(a, g_c);
            for (sx, sy, g, sign) in [
                (x + 1, y, g_a, 1.0),
                (x - 1, y, g_a, -1.0),
                (x, y + 1, g_b, 1.0),
                (x, y - 1, g_b, -1.0),
            ] {
                let r = pixel_ray(camera, sx, sy);
                g_depth[sy * w + sx] += sign * (r[0] * g[0] + r[1] * g[1] + r[2] * g[2]);
            }
        }
    }
    (loss, g_depth, g_normal)
}

/// Rec. 601 luma, the grey value both MVS and the multi-view loss match on.
pub fn luma(rgb: &[f64]) -> Vec<f64> {
    rgb.chunks_exact(3)
        .map(|c| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2])
        .collect()
}

/// The relative pose of a source view from a reference view: X_s = R X_r + t.
#[derive(Debug, Clone, Copy)]
pub struct Pair {
    pub r: [[f64; 3]; 3],
    pub t: [f64; 3],
}

impl Pair {
    pub fn new(reference: &ViewGeometry, source: &ViewGeometry) -> Self {
        use comvs_core::geometry::{mat_mul, mat_vec, sub, transpose};
        let r = mat_mul(&source.pose.rotation, &transpose(&reference.pose.rotation));
        let t = sub(
            source.pose.translation,
            mat_vec(&r, reference.pose.translation),
        );
        Self { r, t }
    }
}

/// Bilinear sample of a one-channel image at pixel-centre coordinates (u, v) (the value of
/// pixel (i, j) sits at (i + 0.5, j + 0.5)), with its gradient; None outside the samplable
/// area [0.5, w − 0.5) × [0.5, h − 0.5).
pub fn bilinear(img: &[f64], w: usize, h: usize, u: f64, v: f64) -> Option<(f64, [f64; 2])> {
    let (x, y) = (u - 0.5, v - 0.5);
    if !(x >= 0.0 && y >= 0.0 && x < (w - 1) as f64 && y < (h - 1) as f64) {
        return None;
    }
    let (i, j) = (x.floor() as usize, y.floor() as usize);
    let (fx, fy) = (x - i as f64, y - j as f64);
    let at = |a: usize, b: usize| img[b * w + a];
    let (p00, p10, p01, p11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
    let top = p00 + (p10 - p00) * fx;
    let bottom = p01 + (p11 - p01) * fx;
    let value = top + (bottom - top) * fy;
    let du = (p10 - p00) * (1.0 - fy) + (p11 - p01) * fy;
    let dv = bottom - top;
    Some((value, [du, dv]))
}

fn project(k: &comvs_core::scene::Intrinsics, x: [f64; 3]) -> [f64; 2] {
    [k.fx * x[0] / x[2] + k.cx, k.fy * x[1] / x[2] + k.cy]
}

/// The multi-view geometric term L_gc, per sampled reference pixel p with rendered depth
/// d_r > 0: X = d_r·ray(p) goes into the source (X_s = R X + t, pixel p_s), picks up the
/// source's rendered depth d_s there (bilinear, all four taps > 0), comes back
/// (Y = Rᵀ(d_s·ray_s(p_s) − t), pixel p'), and e = ‖p' − p‖ is the forward–backward
/// reprojection error. L_gc = Σ min(e, cap) / samples; the source depth is held fixed.
/// Returns (loss, dL/d d_r, e per pixel with −1 where not evaluated).
#[allow(clippy::too_many_arguments)]
pub fn multiview_geometric(
    depth_ref: &[f64],
    depth_src: &[f64],
    reference: &ViewGeometry,
    source: &ViewGeometry,
    sampled: &[bool],
    samples: usize,
    cap: f64,
) -> (f64, Vec<f64>, Vec<f64>) {
    let pair = Pair::new(reference, source);
    let (w, h) = (reference.width as usize, reference.height as usize);
    let (ws, hs) = (source.width as usize, source.height as usize);
    let (kr, ks) = (&reference.intrinsics, &source.intrinsics);
    let n = samples.max(1) as f64;
    let mut loss = 0.0;
    let mut grad = vec![0.0; w * h];
    let mut error = vec![-1.0; w * h];
    let rt = |v: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|k| pair.r[k][i] * v[k]).sum())
    };
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let d = depth_ref[p];
            if !sampled[p] || d <= 0.0 {
                continue;
            }
            let m = pixel_ray(reference, x, y);
            // Forward: X_s(d) = d (R m) + t.
            let rm: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| pair.r[i][k] * m[k]).sum());
            let xs: [f64; 3] = std::array::from_fn(|i| d * rm[i] + pair.t[i]);
            if xs[2] <= 1e-9 {
                continue;
            }
            let ps = project(ks, xs);
            let Some((ds, g_ds)) = bilinear(depth_src, ws, hs, ps[0], ps[1]) else {
                continue;
            };
            let (i0, j0) = (
                (ps[0] - 0.5).floor() as usize,
                (ps[1] - 0.5).floor() as usize,
            );
            if [(0, 0), (1, 0), (0, 1), (1, 1)]
                .iter()
                .any(|&(a, b)| depth_src[(j0 + b) * ws + i0 + a] <= 0.0)
            {
                continue;
            }
            // Back: Y = Rᵀ(ds · q − t), q = K_s⁻¹ [p_s, 1].
            let q = [(ps[0] - ks.cx) / ks.fx, (ps[1] - ks.cy) / ks.fy, 1.0];
            let ysrc: [f64; 3] = std::array::from_fn(|i| ds * q[i] - pair.t[i]);
            let yr = rt(ysrc);
            if yr[2] <= 1e-9 {
                continue;
            }
            let pb = project(kr, yr);
            let c = [x as f64 + 0.5, y as f64 + 0.5];
            let diff = [pb[0] - c[0], pb[1] - c[1]];
            let e = (diff[0] * diff[0] + diff[1] * diff[1]).sqrt();
            error[p] = e;
            loss += e.min(cap) / n;
            if e >= cap || e <= 1e-12 {
                continue;
            }
            // dL/dp' then back through p' = π(K_r Y), Y = Rᵀ(ds q − t), ds(p_s), q(p_s), p_s(d).
            let g_pb = [diff[0] / (e * n), diff[1] / (e * n)];
            let g_yr = [
                g_pb[0] * kr.fx / yr[2],
                g_pb[1] * kr.fy / yr[2],
                -(g_pb[0] * kr.fx * yr[0] + g_pb[1] * kr.fy * yr[1]) / (yr[2] * yr[2]),
            ];
            // Y_r = Rᵀ y_src: dL/dy_src = R g_yr.
            let g_ysrc: [f64; 3] =
                std::array::from_fn(|i| (0..3).map(|k| pair.r[i][k] * g_yr[k]).sum());
            // y_src = ds q − t: through ds and through q(p_s).
            let g_ds_total: f64 = (0..3).map(|i| g_ysrc[i] * q[i]).sum();
            let g_ps = [
                g_ds_total * g_ds[0] + ds * g_ysrc[0] / ks.fx,
                g_ds_total * g_ds[1] + ds * g_ysrc[1] / ks.fy,
            ];
            // p_s = π(K_s X_s), X_s = d R m + t.
            let g_xs = [
                g_ps[0] * ks.fx / xs[2],
                g_ps[1] * ks.fy / xs[2],
                -(g_ps[0] * ks.fx * xs[0] + g_ps[1] * ks.fy * xs[1]) / (xs[2] * xs[2]),
            ];
            grad[p] = (0..3).map(|i| g_xs[i] * rm[i]).sum();
        }
    }
    (loss, grad, error)
}

/// The multi-view photometric term L_pc: for each sampled reference pixel p whose
/// forward–backward error (from [`multiview_geometric`]) is within `max_error`, the NCC of
/// the `(2 radius + 1)²` grey patch around p against the source patch through the plane
/// homography of p's rendered plane, H = K_s (R − t nᵀ/D) K_r⁻¹ (n the rendered normal, D
/// the rendered plane distance: nᵀX = −D on the plane). L_pc = Σ (1 − NCC) / samples over
/// the pixels whose patches lie inside both images and are textured; the source image is
/// fixed. Returns (loss, dL/dn (3 a pixel), dL/dD).
#[allow(clippy::too_many_arguments)]
pub fn multiview_photometric(
    grey_ref: &[f64],
    grey_src: &[f64],
    normal: &[f64],
    distance: &[f64],
    error: &[f64],
    reference: &ViewGeometry,
    source: &ViewGeometry,
    radius: usize,
    max_error: f64,
    samples: usize,
) -> (f64, Vec<f64>, Vec<f64>) {
    let pair = Pair::new(reference, source);
    let (w, h) = (reference.width as usize, reference.height as usize);
    let (ws, hs) = (source.width as usize, source.height as usize);
    let ks = &source.intrinsics;
    let n_samples = samples.max(1) as f64;
    let r = radius as isize;
    let taps = ((2 * radius + 1) * (2 * radius + 1)) as f64;
    let mut loss = 0.0;
    let mut g_normal = vec![0.0; w * h * 3];
    let mut g_dist = vec![0.0; w * h];
    // A = K_s R (applied to rays), c = K_s t.
    let ksm = [[ks.fx, 0.0, ks.cx], [0.0, ks.fy, ks.cy], [0.0, 0.0, 1.0]];
    let a = comvs_core::geometry::mat_mul(&ksm, &pair.r);
    let c = comvs_core::geometry::mat_vec(&ksm, pair.t);
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            if !(error[p] >= 0.0 && error[p] <= max_error) {
                continue;
            }
            let (xi, yi) = (x as isize, y as isize);
            if xi < r || yi < r || xi + r >= w as isize || yi + r >= h as isize {
                continue;
            }
            let nrm = [normal[3 * p], normal[3 * p + 1], normal[3 * p + 2]];
            let dd = distance[p];
            if dd.abs() < 1e-9 {
                continue;
            }
            // Per tap: ref grey, src sample, its gradient in (u, v), and dh/d(n, D) parts.
            let mut refs = Vec::new();
            let mut srcs = Vec::new();
            let mut grads = Vec::new();
            let mut ok = true;
            for dy in -r..=r {
                for dx in -r..=r {
                    let (qx, qy) = ((xi + dx) as usize, (yi + dy) as usize);
                    let m = pixel_ray(reference, qx, qy);
                    let nm = nrm[0] * m[0] + nrm[1] * m[1] + nrm[2] * m[2];
                    let am = comvs_core::geometry::mat_vec(&a, m);
                    let hv: [f64; 3] = std::array::from_fn(|i| am[i] - c[i] * nm / dd);
                    if hv[2] <= 1e-9 {
                        ok = false;
                        break;
                    }
                    let (u, v) = (hv[0] / hv[2], hv[1] / hv[2]);
                    let Some((s, gs)) = bilinear(grey_src, ws, hs, u, v) else {
                        ok = false;
                        break;
                    };
                    refs.push(grey_ref[qy * w + qx]);
                    srcs.push(s);
                    grads.push((gs, hv, m, nm));
                }
                if !ok {
                    break;
                }
            }
            if !ok {
                continue;
            }
            let mean = |v: &[f64]| v.iter().sum::<f64>() / taps;
            let (ma, ms) = (mean(&refs), mean(&srcs));
            let va = refs.iter().map(|a| (a - ma) * (a - ma)).sum::<f64>() / taps;
            let vs = srcs.iter().map(|s| (s - ms) * (s - ms)).sum::<f64>() / taps;
            if va < 1e-6 || vs < 1e-6 {
                continue;
            }
            let cov = refs
                .iter()
                .zip(&srcs)
                .map(|(a, s)| (a - ma) * (s - ms))
                .sum::<f64>()
                / taps;
            let ncc = cov / (va * vs).sqrt();
            loss += (1.0 - ncc) / n_samples;
            // dNCC/ds_k = ((a_k − ma) − cov (s_k − ms) / vs) / (taps sqrt(va vs)).
            let norm = taps * (va * vs).sqrt();
            for (k, (gs, hv, m, nm)) in grads.iter().enumerate() {
                let g_s = -((refs[k] - ma) - cov * (srcs[k] - ms) / vs) / norm / n_samples;
                // s(u, v), u = h_x/h_z, v = h_y/h_z.
                let g_h = [
                    g_s * gs[0] / hv[2],
                    g_s * gs[1] / hv[2],
                    -g_s * (gs[0] * hv[0] + gs[1] * hv[1]) / (hv[2] * hv[2]),
                ];
                // h = A m − c (n·m)/D.
                let gc: f64 = (0..3).map(|i| g_h[i] * c[i]).sum();
                for i in 0..3 {
                    g_normal[3 * p + i] -= gc * m[i] / dd;
                }
                g_dist[p] += gc * nm / (dd * dd);
            }
        }
    }
    (loss, g_normal, g_dist)
}

#[cfg(test)]
mod tests {
    use super::*;
    use comvs_core::geometry::Pose;
    use comvs_core::random::Rng;
    use comvs_core::scene::Intrinsics;

    fn camera(w: u32, h: u32) -> ViewGeometry {
        ViewGeometry {
            width: w,
            height: h,
            intrinsics: Intrinsics {
                fx: 20.0,
                fy: 21.0,
                cx: w as f64 * 0.45,
                cy: h as f64 * 0.55,
            },
            pose: Pose::from_quat_translation([1.0, 0.0, 0.0, 0.0], [0.0; 3]),
        }
    }

    /// Central differences of `f` at a few coordinates against `grad`.
    fn check(name: &str, x: &mut [f64], grad: &[f64], f: &dyn Fn(&[f64]) -> f64, rng: &mut Rng) {
        let scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs())).max(1e-12);
        for _ in 0..40 {
            let i = (rng.next_u64() as usize) % x.len();
            let e = 1e-6;
            let keep = x[i];
            x[i] = keep + e;
            let up = f(x);
            x[i] = keep - e;
            let down = f(x);
            x[i] = keep;
            let fd = (up - down) / (2.0 * e);
            assert!(
                (fd - grad[i]).abs() <= 1e-4 * scale,
                "{name}: coordinate {i}: analytic {} vs finite differences {fd}",
                grad[i]
            );
        }
    }

    #[test]
    fn rgb_loss_gradient_matches_finite_differences() {
        let mut rng = Rng::new(1);
        let (w, h) = (17, 13);
        let target: Vec<f64> = (0..w * h * 3).map(|_| rng.f64()).collect();
        // Away from |x − y| = 0 so the L1 kink is not straddled.
        let mut render: Vec<f64> = target
            .iter()
            .map(|t| t + if rng.f64() < 0.5 { 0.1 } else { -0.1 } + 0.05 * rng.f64())
            .collect();
        for dssim in [0.0, 0.2, 1.0] {
            let (_, grad) = rgb_loss(&render, &target, w, h, dssim);
            let f = |r: &[f64]| rgb_loss(r, &target, w, h, dssim).0;
            check(&format!("rgb λ={dssim}"), &mut render, &grad, &f, &mut rng);
        }
        // Identical images: SSIM 1, loss 0.
        assert!(rgb_loss(&target, &target, w, h, 0.2).0.abs() < 1e-12);
        // The value-only SSIM agrees with the loss's.
        let (one_minus, _) = rgb_loss(&render, &target, w, h, 1.0);
        assert!((ssim(&render, &target, w, h) - (1.0 - one_minus)).abs() < 1e-12);
    }

    #[test]
    fn depth_loss_gradient_matches_finite_differences() {
        let mut rng = Rng::new(2);
        let target: Vec<f64> = (0..200).map(|_| 1.0 + rng.f64()).collect();
        let valid: Vec<bool> = (0..200).map(|i| i % 7 != 0).collect();
        let mut depth: Vec<f64> = target
            .iter()
            .map(|t| t + 0.3 * (rng.f64() - 0.5) + 0.2)
            .collect();
        let (_, grad) = depth_loss(&depth, &target, &valid);
        assert_eq!(grad[7], 0.0, "invalid pixels get no gradient");
        let f = |d: &[f64]| depth_loss(d, &target, &valid).0;
        check("depth", &mut depth, &grad, &f, &mut rng);
    }

    #[test]
    fn depth_normal_gradient_matches_finite_differences() {
        let mut rng = Rng::new(3);
        let cam = camera(12, 10);
        let (w, h) = (12, 10);
        // A bumpy surface in front of the camera and noisy normals near its own.
        let mut depth: Vec<f64> = (0..w * h)
            .map(|i| 2.0 + 0.1 * ((i % w) as f64 * 0.7).sin() + 0.05 * rng.f64())
            .collect();
        depth[5] = 0.0; // a hole: its neighbours' stencils are skipped
        let mut normal: Vec<f64> = (0..w * h)
            .flat_map(|_| [0.3 * (rng.f64() - 0.5), 0.3 * (rng.f64() - 0.5), -1.0])
            .collect();
        let target: Vec<f64> = (0..w * h * 3).map(|_| rng.f64()).collect();
        let weights = edge_weights(&target, w, h);
        let (_, gd, gn) = depth_normal_loss(&depth, &normal, &weights, &cam);
        let f = |d: &[f64]| depth_normal_loss(d, &normal, &weights, &cam).0;
        check("depth-normal / depth", &mut depth, &gd, &f, &mut rng);
        let depth2 = depth.clone();
        let f = |n: &[f64]| depth_normal_loss(&depth2, n, &weights, &cam).0;
        check("depth-normal / normal", &mut normal, &gn, &f, &mut rng);
    }

    #[test]
    fn a_plane_facing_the_camera_has_its_normal_from_depth() {
        // z = 3 everywhere: N_d = (0, 0, −1) (towards the camera), so a matching N costs 0.
        let cam = camera(9, 8);
        let depth = vec![3.0; 72];
        let normal: Vec<f64> = (0..72).flat_map(|_| [0.0, 0.0, -1.0]).collect();
        let weights = vec![1.0; 72];
        let (loss, _, _) = depth_normal_loss(&depth, &normal, &weights, &cam);
        assert!(loss.abs() < 1e-12, "{loss}");
    }

    fn pair_views(w: u32, h: u32) -> (ViewGeometry, ViewGeometry) {
        let reference = camera(w, h);
        let mut source = camera(w, h);
        // A small turn and shift.
        let a: f64 = 0.05;
        source.pose = Pose {
            rotation: [
                [a.cos(), 0.0, a.sin()],
                [0.0, 1.0, 0.0],
                [-a.sin(), 0.0, a.cos()],
            ],
            translation: [-0.2, 0.03, 0.01],
        };
        (reference, source)
    }

    #[test]
    fn multiview_geometric_gradient_matches_finite_differences() {
        let mut rng = Rng::new(12);
        let (w, h) = (14, 11);
        let (r, s) = pair_views(w, h);
        let depth = |rng: &mut Rng| -> Vec<f64> {
            (0..w * h)
                .map(|i| 2.0 + 0.2 * ((i % w) as f64 * 0.4).sin() + 0.05 * rng.f64())
                .collect()
        };
        let mut d_ref = depth(&mut rng);
        let d_src = depth(&mut rng);
        let sampled: Vec<bool> = (0..(w * h) as usize).map(|i| i % 3 != 1).collect();
        let samples = sampled.iter().filter(|&&v| v).count();
        let (_, grad, err) = multiview_geometric(&d_ref, &d_src, &r, &s, &sampled, samples, 4.0);
        assert!(err.iter().filter(|&&e| e >= 0.0).count() > 30, "{err:?}");
        let f = |d: &[f64]| multiview_geometric(d, &d_src, &r, &s, &sampled, samples, 4.0).0;
        check("multiview geometric", &mut d_ref, &grad, &f, &mut rng);
        // Consistent depths (the same plane from both sides) have no error.
        let plane = vec![3.0; (w * h) as usize];
        let mut s0 = s;
        s0.pose = Pose::from_quat_translation([1.0, 0.0, 0.0, 0.0], [-0.1, 0.0, 0.0]);
        let (loss, _, err) = multiview_geometric(&plane, &plane, &r, &s0, &sampled, samples, 4.0);
        assert!(loss < 1e-9, "{loss}");
        assert!(err.iter().any(|&e| e >= 0.0));
    }

    #[test]
    fn multiview_photometric_gradient_matches_finite_differences() {
        let mut rng = Rng::new(13);
        let (w, h) = (16, 12);
        let (r, s) = pair_views(w, h);
        // A smooth texture seen on the plane z = 2.5 in both views (only the ref image needs
        // to be consistent for NCC; the gradient check holds for any images).
        let tex = |u: f64, v: f64| 0.5 + 0.3 * (0.9 * u).sin() * (0.7 * v + 0.3).cos();
        let grey_ref: Vec<f64> = (0..w * h)
            .map(|i| tex((i % w) as f64, (i / w) as f64))
            .collect();
        let grey_src: Vec<f64> = (0..w * h)
            .map(|i| tex((i % w) as f64 + 0.7, (i / w) as f64 + 0.2) + 0.01 * rng.f64())
            .collect();
        let mut normal: Vec<f64> = (0..w * h)
            .flat_map(|_| [0.05 * (rng.f64() - 0.5), 0.05 * (rng.f64() - 0.5), -1.0])
            .collect();
        let mut distance: Vec<f64> = (0..w * h).map(|_| 2.5 + 0.1 * rng.f64()).collect();
        let error = vec![0.5; (w * h) as usize];
        let samples = (w * h) as usize;
        let (loss, g_n, g_d) = multiview_photometric(
            &grey_ref, &grey_src, &normal, &distance, &error, &r, &s, 2, 1.0, samples,
        );
        assert!(loss > 0.0);
        let dist = distance.clone();
        let f = |n: &[f64]| {
            multiview_photometric(
                &grey_ref, &grey_src, n, &dist, &error, &r, &s, 2, 1.0, samples,
            )
            .0
        };
        check(
            "multiview photometric / normal",
            &mut normal,
            &g_n,
            &f,
            &mut rng,
        );
        let nrm = normal.clone();
        let f = |d: &[f64]| {
            multiview_photometric(
                &grey_ref, &grey_src, &nrm, d, &error, &r, &s, 2, 1.0, samples,
            )
            .0
        };
        check(
            "multiview photometric / distance",
            &mut distance,
            &g_d,
            &f,
            &mut rng,
        );
        // Pixels over the error bound are left out.
        let far = vec![5.0; (w * h) as usize];
        let (loss, _, _) = multiview_photometric(
            &grey_ref, &grey_src, &normal, &distance, &far, &r, &s, 2, 1.0, samples,
        );
        assert_eq!(loss, 0.0);
    }
}
