//! CPU twin of the PatchMatch matching cost in `shaders/common/patchmatch.wgsl`: the same
//! arithmetic in f32, in the same order, so tests can compare the kernel against it.
// `!(x > 0.0)` is deliberate: it is true for NaN, exactly as in the WGSL.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::gpu::{FLAG_GEOMETRIC, PatchMatchParams, SourceCamera};

const WINDOW_RADIUS: i32 = 4;
const WINDOW_STEP: usize = 2;
const MIN_VARIANCE: f32 = 1e-5;

pub struct CostInputs<'a> {
    pub params: PatchMatchParams,
    pub sources: &'a [SourceCamera],
    pub ref_image: &'a [f32],
    pub src_images: &'a [f32],
    pub src_depths: &'a [f32],
}

type V3 = [f32; 3];

/// Mirrors the WGSL private window state (`load_ref_window`).
struct RefWindow {
    w: [f32; 25],
    v: [f32; 25],
    sum_w: f32,
    mean: f32,
    var: f32,
}

fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn rows_mul(r: &[[f32; 4]; 3], x: V3) -> V3 {
    [0, 1, 2].map(|i| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2] + r[i][3])
}

impl CostInputs<'_> {
    fn ref_ray(&self, px: [f32; 2]) -> V3 {
        let p = &self.params;
        [(px[0] - p.cx) / p.fx, (px[1] - p.cy) / p.fy, 1.0]
    }

    fn to_pixel_row(&self, h: V3) -> V3 {
        let p = &self.params;
        let (a, b) = (h[0] / p.fx, h[1] / p.fy);
        [a, b, h[2] - a * p.cx - b * p.cy]
    }

    fn ref_pixel(&self, x: i32, y: i32) -> f32 {
        let p = &self.params;
        let cx = x.clamp(0, p.width as i32 - 1);
        let cy = y.clamp(0, p.height as i32 - 1);
        self.ref_image[(cy as u32 * p.width + cx as u32) as usize]
    }

    fn src_sample(&self, s: &SourceCamera, uv: [f32; 2]) -> f32 {
        let (w, h) = (s.size[0] as i32, s.size[1] as i32);
        let f = [uv[0] - 0.5, uv[1] - 0.5];
        let (x0f, y0f) = (f[0].floor(), f[1].floor());
        let (ax, ay) = (f[0] - x0f, f[1] - y0f);
        let x0 = (x0f as i32).clamp(0, w - 1);
        let x1 = (x0f as i32 + 1).clamp(0, w - 1);
        let y0 = (y0f as i32).clamp(0, h - 1);
        let y1 = (y0f as i32 + 1).clamp(0, h - 1);
        let o = s.size[2] as usize;
        let at = |x: i32, y: i32| self.src_images[o + (y * w + x) as usize];
        let top = at(x0, y0) * (1.0 - ax) + at(x1, y0) * ax;
        let bottom = at(x0, y1) * (1.0 - ax) + at(x1, y1) * ax;
        top * (1.0 - ay) + bottom * ay
    }

    fn project(s: &SourceCamera, x: V3) -> [f32; 2] {
        [s.k[0] * x[0] / x[2] + s.k[2], s.k[1] * x[1] / x[2] + s.k[3]]
    }

    fn inside(s: &SourceCamera, uv: [f32; 2]) -> bool {
        !(uv[0] < 0.0 || uv[1] < 0.0 || uv[0] >= s.size[0] as f32 || uv[1] >= s.size[1] as f32)
    }

    pub fn geometric_error(&self, s: &SourceCamera, x_ref: V3, px: [f32; 2]) -> f32 {
        let p = &self.params;
        let xs = rows_mul(&s.ref_to_src, x_ref);
        if xs[2] <= 0.0 {
            return p.geom_max;
        }
        let uv = Self::project(s, xs);
        if !Self::inside(s, uv) {
            return p.geom_max;
        }
        let (ix, iy) = (uv[0] as u32, uv[1] as u32);
        let ds = self.src_depths[(s.size[2] + iy * s.size[0] + ix) as usize];
        if !(ds > 0.0) {
            return p.geom_max;
        }
        let centre = [ix as f32 + 0.5, iy as f32 + 0.5];
        let back = [
            (centre[0] - s.k[2]) / s.k[0] * ds,
            (centre[1] - s.k[3]) / s.k[1] * ds,
            ds,
        ];
        let xr = rows_mul(&s.src_to_ref, back);
        if xr[2] <= 0.0 {
            return p.geom_max;
        }
        let b = [p.fx * xr[0] / xr[2] + p.cx, p.fy * xr[1] / xr[2] + p.cy];
        ((b[0] - px[0]).powi(2) + (b[1] - px[1]).powi(2))
            .sqrt()
            .min(p.geom_max)
    }

    /// The reference window of (x, y): weights, values, weighted mean and variance.
    fn ref_window(&self, x: i32, y: i32) -> RefWindow {
        let p = &self.params;
        let centre_i = self.ref_pixel(x, y);
        let inv_2ss = 1.0 / (2.0 * p.sigma_spatial * p.sigma_spatial);
        let inv_2sc = 1.0 / (2.0 * p.sigma_color * p.sigma_color);
        let mut win = RefWindow {
            w: [0.0; 25],
            v: [0.0; 25],
            sum_w: 0.0,
            mean: 0.0,
            var: 0.0,
        };
        let (mut sw, mut sr, mut srr) = (0.0f32, 0.0f32, 0.0f32);
        let mut t = 0;
        for dy in (-WINDOW_RADIUS..=WINDOW_RADIUS).step_by(WINDOW_STEP) {
            for dx in (-WINDOW_RADIUS..=WINDOW_RADIUS).step_by(WINDOW_STEP) {
                let ir = self.ref_pixel(x + dx, y + dy);
                let di = ir - centre_i;
                let w = (-((dx * dx + dy * dy) as f32) * inv_2ss - di * di * inv_2sc).exp();
                win.w[t] = w;
                win.v[t] = ir;
                sw += w;
                sr += w * ir;
                srr += w * ir * ir;
                t += 1;
            }
        }
        win.sum_w = sw;
        win.mean = sr / sw;
        win.var = srr / sw - win.mean * win.mean;
        win
    }

    /// 1 − bilateral-weighted NCC of plane (n, d) at (x, y) against source `si`.
    pub fn view_cost(&self, si: usize, x: i32, y: i32, n: V3, d: f32) -> f32 {
        self.view_cost_with(&self.ref_window(x, y), si, x, y, n, d)
    }

    fn view_cost_with(&self, win: &RefWindow, si: usize, x: i32, y: i32, n: V3, d: f32) -> f32 {
        let p = &self.params;
        let s = &self.sources[si];
        let px = [x as f32 + 0.5, y as f32 + 0.5];
        let rp = self.ref_ray(px);
        let rho = d * dot(n, rp);
        if rho.abs() < 1e-8 || win.var < MIN_VARIANCE {
            return p.bad_cost;
        }
        let cs = rows_mul(&s.ref_to_src, rp.map(|c| c * d));
        if cs[2] <= 0.0 {
            return p.bad_cost;
        }
        if !Self::inside(s, Self::project(s, cs)) {
            return p.bad_cost;
        }
        let inv_rho = 1.0 / rho;
        let m = [0, 1, 2].map(|i| {
            let r = s.ref_to_src[i];
            let k = r[3] * inv_rho;
            [r[0] + k * n[0], r[1] + k * n[1], r[2] + k * n[2]]
        });
        let comb = |a: f32, u: V3, b: f32, v: V3| {
            [
                a * u[0] + b * v[0],
                a * u[1] + b * v[1],
                a * u[2] + b * v[2],
            ]
        };
        let h0 = self.to_pixel_row(comb(s.k[0], m[0], s.k[2], m[2]));
        let h1 = self.to_pixel_row(comb(s.k[1], m[1], s.k[3], m[2]));
        let h2 = self.to_pixel_row(m[2]);
        let np = self.to_pixel_row(n);
        let (mut ss, mut sss, mut srs) = (0.0f32, 0.0f32, 0.0f32);
        let mut t = 0;
        for dy in (-WINDOW_RADIUS..=WINDOW_RADIUS).step_by(WINDOW_STEP) {
            for dx in (-WINDOW_RADIUS..=WINDOW_RADIUS).step_by(WINDOW_STEP) {
                let q = [(x + dx) as f32 + 0.5, (y + dy) as f32 + 0.5, 1.0];
                let nq = dot(np, q);
                let hz = dot(h2, q);
                if nq.abs() < 1e-8 || rho * nq * hz <= 0.0 {
                    return p.bad_cost;
                }
                let inv_hz = 1.0 / hz;
                let uv = [dot(h0, q) * inv_hz, dot(h1, q) * inv_hz];
                let is = self.src_sample(s, uv);
                let w = win.w[t];
                ss += w * is;
                sss += w * is * is;
                srs += w * win.v[t] * is;
                t += 1;
            }
        }
        let ms = ss / win.sum_w;
        let vs = sss / win.sum_w - ms * ms;
        if vs < MIN_VARIANCE {
            return p.bad_cost;
        }
        let ncc = (srs / win.sum_w - win.mean * ms) / (win.var * vs).sqrt();
        (1.0 - ncc).clamp(0.0, 2.0)
    }

    /// Mean of the `top_k` lowest per-view costs (with the geometric term when flagged).
    pub fn hypothesis_cost(&self, x: i32, y: i32, n: V3, d: f32) -> f32 {
        let p = &self.params;
        if !(d > 0.0) || !((dot(n, n) - 1.0).abs() < 1e-3) {
            return p.bad_cost;
        }
        let count = (p.n_src as usize).min(8);
        if count == 0 {
            return p.bad_cost;
        }
        let px = [x as f32 + 0.5, y as f32 + 0.5];
        let x_ref = self.ref_ray(px).map(|c| c * d);
        let win = self.ref_window(x, y);
        let mut c: Vec<f32> = (0..count)
            .map(|i| {
                let mut ci = self.view_cost_with(&win, i, x, y, n, d);
                if p.flags & FLAG_GEOMETRIC != 0 {
                    ci += p.geom_weight * self.geometric_error(&self.sources[i], x_ref, px);
                }
                ci
            })
            .collect();
        c.sort_by(f32::total_cmp);
        let k = (p.top_k as usize).clamp(1, count);
        c[..k].iter().sum::<f32>() / k as f32
    }
}
