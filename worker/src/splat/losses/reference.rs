//! CPU references of the image-space losses in f64, the twins of the loss kernels. Each
//! returns the loss value and its gradient with respect to the rendered outputs it reads;
//! the tests check the gradients against finite differences of the values, then the kernels
//! against these.
//!
//! Images are row-major; `rgb` has 3 values per pixel, `depth` and `mask` one, normals 3.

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

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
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
}
