//! The photometric term of the refinement and its gradient with respect to the mesh
//! vertices (ARCHITECTURE.md, "Mesh refinement").
//!
//! For a pair (reference view i, source view j): every pixel x of i that sees face f at
//! camera depth z(x) is lifted to the surface point X = C_i + z(x)·r(x) (r: the pixel's
//! ray with unit camera z) and looked up in j, I_ij(x) = I_j(Π_j(X)) (bilinear), when X is
//! visible there (j's own depth rendering agrees within `occlusion_tolerance`). The energy
//! is Σ_x (1 − ZNCC_x) over the windows W(x) of (2r+1)² pixels that are all valid and whose
//! reference variance reaches `min_variance`, with
//!   ZNCC_x = cov(I_i, I_ij) / √((var I_i + ε)(var I_ij + ε))   (moments over W(x)).
//! Its derivative by one sample b_y = I_ij(y) is
//!   ∂E/∂b_y = −Σ_{x: y∈W(x)} [α_x (a_y − μa_x) − β_x (b_y − μb_x)],
//!   α_x = 1 / (n √D_x),  β_x = ZNCC_x / (n (var_b,x + ε)),
//! computed with box filters. b_y depends on z(y) through the projection into j:
//!   ∂b_y/∂z = ∇I_j · ∂Π_j/∂X · r(y).
//! With the face assignment fixed, z(y) is where the ray meets the face's plane, and moving
//! vertex k of that face by δ moves the depth by b_k (n̂·δ)/(n̂·r) to first order (b_k: the
//! point's barycentric coordinate), so
//!   ∂E/∂V_k = Σ_y ∂E/∂z(y) · b_k(y) · n̂_f / (n̂_f · r(y)).
//! The gradient is that of the discrete energy (the finite-difference test checks it);
//! visibility is held fixed within a step, as in Vu et al. 2012.

use comvs_core::geometry::{Vec3, cross, dot, sub};
use comvs_core::scene::ViewGeometry;

use super::raster::{NEAR, NO_FACE, Raster, ray_plane, to_camera, world_ray};

/// Added to both variances: keeps ZNCC defined on flat source windows.
pub const VARIANCE_EPS: f64 = 1e-6;

/// Rays meeting a face at less than this cosine are grazing: their depth is ill-posed and
/// they move no vertex.
pub const MIN_COSINE: f64 = 0.1;

/// One view at one scale: its camera, grey image in [0, 1] and the mesh rendered in it.
#[derive(Debug, Clone, Copy)]
pub struct Level<'a> {
    pub view: &'a ViewGeometry,
    pub grey: &'a [f32],
    pub raster: &'a Raster,
}

#[derive(Debug, Clone, Copy)]
pub struct PhotoParams {
    pub window_radius: u32,
    pub min_variance: f64,
    pub occlusion_tolerance: f64,
}

/// Per-vertex sums of the photometric gradient.
#[derive(Debug, Clone, Default)]
pub struct VertexGradient {
    /// ∂E/∂V.
    pub grad: Vec<Vec3>,
    /// Σ b_k over the pixels that moved the vertex.
    pub weight: Vec<f64>,
    /// Σ b_k · (pixel footprint z / f) over them: weight × the mean footprint.
    pub footprint: Vec<f64>,
}

impl VertexGradient {
    pub fn new(vertices: usize) -> Self {
        Self {
            grad: vec![[0.0; 3]; vertices],
            weight: vec![0.0; vertices],
            footprint: vec![0.0; vertices],
        }
    }
}

/// A pair's share of the energy.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PairTerm {
    /// Σ (1 − ZNCC) over the valid windows.
    pub energy: f64,
    pub windows: usize,
}

/// Per reference pixel: whether its point is seen in the source view, and there the
/// sample I_ij, ∂I_ij/∂z, the camera depth z and the point's barycentric coordinates in its
/// face. The GPU kernel `refine_lookup.wgsl` ([`super::gpu`]) computes the same.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lookup {
    /// 1 where the pixel's point is valid, else 0.
    pub valid: Vec<f64>,
    pub b: Vec<f64>,
    pub db_dz: Vec<f64>,
    pub depth: Vec<f64>,
    pub bary: Vec<[f64; 3]>,
}

impl Lookup {
    pub fn empty(pixels: usize) -> Self {
        Self {
            valid: vec![0.0; pixels],
            b: vec![0.0; pixels],
            db_dz: vec![0.0; pixels],
            depth: vec![0.0; pixels],
            bary: vec![[0.0; 3]; pixels],
        }
    }
}

/// The term of pair (`reference`, `source`) for the mesh at `positions`; adds its gradient
/// into `grad` when given.
pub fn pair_term(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    reference: Level,
    source: Level,
    params: &PhotoParams,
    grad: Option<&mut VertexGradient>,
) -> PairTerm {
    let l = lookup(positions, triangles, reference, source, params);
    pair_term_from(&l, positions, triangles, reference, params, grad)
}

/// The lookup of every reference pixel in the source view (the CPU twin of the GPU kernel).
pub fn lookup(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    reference: Level,
    source: Level,
    params: &PhotoParams,
) -> Lookup {
    let (w, h) = (
        reference.view.width as usize,
        reference.view.height as usize,
    );
    let (sw, sh) = (source.view.width as usize, source.view.height as usize);
    let mut l = Lookup::empty(w * h);
    if sw < 2 || sh < 2 {
        return l;
    }
    let cam = to_camera(reference.view, positions);
    let centre = reference.view.centre();
    let ks = source.view.intrinsics;
    let rs = &source.view.pose.rotation;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let f = reference.raster.face[i];
            if f == NO_FACE {
                continue;
            }
            let c = [x as f64 + 0.5, y as f64 + 0.5];
            let t = triangles[f as usize];
            let Some((z, bc)) = ray_plane(reference.view, c, t.map(|v| cam[v as usize])) else {
                continue;
            };
            if z < NEAR {
                continue;
            }
            let r = world_ray(reference.view, c);
            let world = [
                centre[0] + z * r[0],
                centre[1] + z * r[1],
                centre[2] + z * r[2],
            ];
            let q = source.view.pose.to_camera(world);
            if q[2] < NEAR {
                continue;
            }
            let u = ks.fx * q[0] / q[2] + ks.cx;
            let v = ks.fy * q[1] / q[2] + ks.cy;
            if !(u >= 0.5 && v >= 0.5 && u <= sw as f64 - 0.5 && v <= sh as f64 - 0.5) {
                continue;
            }
            let seen = source.raster.depth[(v as usize).min(sh - 1) * sw + (u as usize).min(sw - 1)]
                as f64;
            if seen <= 0.0 || (q[2] - seen).abs() > params.occlusion_tolerance * seen {
                continue;
            }
            let (value, gu, gv) = bilinear(source.grey, (sw, sh), u - 0.5, v - 0.5);
            // ∂q/∂z = R_j r, then the projection's Jacobian.
            let dq = [
                rs[0][0] * r[0] + rs[0][1] * r[1] + rs[0][2] * r[2],
                rs[1][0] * r[0] + rs[1][1] * r[1] + rs[1][2] * r[2],
                rs[2][0] * r[0] + rs[2][1] * r[1] + rs[2][2] * r[2],
            ];
            let du = ks.fx * (dq[0] * q[2] - q[0] * dq[2]) / (q[2] * q[2]);
            let dv = ks.fy * (dq[1] * q[2] - q[1] * dq[2]) / (q[2] * q[2]);
            l.valid[i] = 1.0;
            l.b[i] = value;
            l.db_dz[i] = gu * du + gv * dv;
            l.depth[i] = z;
            l.bary[i] = bc;
        }
    }
    l
}

/// The term of a pair from its lookup: window moments, energy and (when `grad` is given)
/// the vertex gradient.
pub fn pair_term_from(
    l: &Lookup,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    reference: Level,
    params: &PhotoParams,
    grad: Option<&mut VertexGradient>,
) -> PairTerm {
    let (w, h) = (
        reference.view.width as usize,
        reference.view.height as usize,
    );
    let n = w * h;
    let (valid, b, db_dz, depth, bary) = (&l.valid, &l.b, &l.db_dz, &l.depth, &l.bary);
    let a: Vec<f64> = (0..n)
        .map(|i| {
            if valid[i] > 0.0 {
                reference.grey[i] as f64
            } else {
                0.0
            }
        })
        .collect();

    // Window moments by box filters; a window counts only when all its pixels are valid.
    let r = params.window_radius as usize;
    let size = (w, h);
    let count = box_sum(valid, size, r);
    let sa = box_sum(&a, size, r);
    let sb = box_sum(b, size, r);
    let saa = box_sum(&a.iter().map(|v| v * v).collect::<Vec<_>>(), size, r);
    let sbb = box_sum(&b.iter().map(|v| v * v).collect::<Vec<_>>(), size, r);
    let sab = box_sum(
        &a.iter()
            .zip(b.iter())
            .map(|(x, y)| x * y)
            .collect::<Vec<_>>(),
        size,
        r,
    );
    let full = ((2 * r + 1) * (2 * r + 1)) as f64;
    let mut term = PairTerm::default();
    let mut alpha = vec![0.0f64; n];
    let mut alpha_mu = vec![0.0f64; n];
    let mut beta = vec![0.0f64; n];
    let mut beta_mu = vec![0.0f64; n];
    for i in 0..n {
        if count[i] < full - 0.5 {
            continue;
        }
        let (ma, mb) = (sa[i] / full, sb[i] / full);
        let va = saa[i] / full - ma * ma;
        if va < params.min_variance {
            continue;
        }
        let vb = (sbb[i] / full - mb * mb).max(0.0);
        let cov = sab[i] / full - ma * mb;
        let d = (va + VARIANCE_EPS) * (vb + VARIANCE_EPS);
        let rho = cov / d.sqrt();
        term.energy += 1.0 - rho;
        term.windows += 1;
        alpha[i] = 1.0 / (full * d.sqrt());
        alpha_mu[i] = alpha[i] * ma;
        beta[i] = rho / (full * (vb + VARIANCE_EPS));
        beta_mu[i] = beta[i] * mb;
    }
    let Some(grad) = grad else {
        return term;
    };
    let s_alpha = box_sum(&alpha, size, r);
    let s_alpha_mu = box_sum(&alpha_mu, size, r);
    let s_beta = box_sum(&beta, size, r);
    let s_beta_mu = box_sum(&beta_mu, size, r);
    let normals: Vec<Vec3> = triangles
        .iter()
        .map(|t| unit_normal(t.map(|v| positions[v as usize])))
        .collect();
    let inv_f = 1.0 / reference.view.intrinsics.fx;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if valid[i] == 0.0 || s_alpha[i] == 0.0 {
                continue;
            }
            let de_db = -(a[i] * s_alpha[i] - s_alpha_mu[i] - b[i] * s_beta[i] + s_beta_mu[i]);
            let de_dz = de_db * db_dz[i];
            let f = reference.raster.face[i] as usize;
            let nf = normals[f];
            let ray = world_ray(reference.view, [x as f64 + 0.5, y as f64 + 0.5]);
            let nr = dot(nf, ray);
            if nr.abs() < MIN_COSINE * dot(ray, ray).sqrt() {
                continue;
            }
            let coef = de_dz / nr;
            for (k, &v) in triangles[f].iter().enumerate() {
                let bk = bary[i][k];
                let g = &mut grad.grad[v as usize];
                for c in 0..3 {
                    g[c] += coef * bk * nf[c];
                }
                grad.weight[v as usize] += bk;
                grad.footprint[v as usize] += bk * depth[i] * inv_f;
            }
        }
    }
    term
}

/// Bilinear sample of a row-major image at continuous pixel-index coordinates (pixel centres
/// at integers) with its derivatives by x and y; (x, y) must lie in [0, w−1] × [0, h−1].
pub fn bilinear(image: &[f32], (w, h): (usize, usize), x: f64, y: f64) -> (f64, f64, f64) {
    let x0 = (x.floor() as usize).min(w - 2);
    let y0 = (y.floor() as usize).min(h - 2);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize| image[yy * w + xx] as f64;
    let (i00, i10, i01, i11) = (
        at(x0, y0),
        at(x0 + 1, y0),
        at(x0, y0 + 1),
        at(x0 + 1, y0 + 1),
    );
    let value = (1.0 - fy) * ((1.0 - fx) * i00 + fx * i10) + fy * ((1.0 - fx) * i01 + fx * i11);
    let dx = (1.0 - fy) * (i10 - i00) + fy * (i11 - i01);
    let dy = (1.0 - fx) * (i01 - i00) + fx * (i11 - i10);
    (value, dx, dy)
}

/// Σ of `values` over the (2r+1)² window around each pixel, pixels outside the image left
/// out (so a border window's count of valid pixels falls short).
pub fn box_sum(values: &[f64], (w, h): (usize, usize), r: usize) -> Vec<f64> {
    // Integral image with a zero row and column in front.
    let mut s = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            row += values[y * w + x];
            s[(y + 1) * (w + 1) + x + 1] = s[y * (w + 1) + x + 1] + row;
        }
    }
    let mut out = vec![0.0f64; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
            out[y * w + x] = s[y1 * (w + 1) + x1] - s[y0 * (w + 1) + x1] - s[y1 * (w + 1) + x0]
                + s[y0 * (w + 1) + x0];
        }
    }
    out
}

pub fn unit_normal(p: [Vec3; 3]) -> Vec3 {
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let l = dot(n, n).sqrt();
    if l > 0.0 {
        n.map(|c| c / l)
    } else {
        [0.0, 0.0, 0.0]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::raster::rasterize;
    use super::*;
    use comvs_core::geometry::Pose;
    use comvs_core::scene::Intrinsics;

    /// A camera at `centre` looking along +z (world), `w × h` pixels.
    pub fn camera(w: u32, h: u32, centre: Vec3) -> ViewGeometry {
        ViewGeometry {
            width: w,
            height: h,
            intrinsics: Intrinsics {
                fx: w as f64,
                fy: w as f64,
                cx: w as f64 / 2.0,
                cy: h as f64 / 2.0,
            },
            pose: Pose {
                rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                translation: centre.map(|c| -c),
            },
        }
    }

    /// A grey texture on the world plane z = `plane_z`, as `view` sees it.
    pub fn render_plane(view: &ViewGeometry, plane_z: f64) -> Vec<f32> {
        let c = view.centre();
        let mut out = Vec::new();
        for y in 0..view.height {
            for x in 0..view.width {
                let r = world_ray(view, [x as f64 + 0.5, y as f64 + 0.5]);
                let t = (plane_z - c[2]) / r[2];
                let p = [c[0] + t * r[0], c[1] + t * r[1]];
                out.push(texture(p) as f32);
            }
        }
        out
    }

    pub fn texture(p: [f64; 2]) -> f64 {
        0.5 + 0.2 * (7.0 * p[0]).sin() * (5.0 * p[1]).cos()
            + 0.15 * (11.0 * p[1] + 3.0 * p[0]).sin()
    }

    /// An `n × n` vertex grid over [−s, s]² at height `z` (+ `bump(x, y)`).
    pub fn grid(
        n: usize,
        s: f64,
        z: f64,
        bump: impl Fn(usize, usize) -> f64,
    ) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let x = -s + 2.0 * s * i as f64 / (n - 1) as f64;
                let y = -s + 2.0 * s * j as f64 / (n - 1) as f64;
                p.push([x, y, z + bump(i, j)]);
            }
        }
        let mut t = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
                t.push([a, c, b]);
                t.push([b, c, d]);
            }
        }
        (p, t)
    }

    #[test]
    fn box_sum_matches_brute_force() {
        let mut rng = comvs_core::random::Rng::new(3);
        for (w, h, r) in [(1, 1, 1), (5, 3, 2), (9, 7, 1), (4, 11, 3)] {
            let v: Vec<f64> = (0..w * h).map(|_| rng.f64()).collect();
            let s = box_sum(&v, (w, h), r);
            for y in 0..h {
                for x in 0..w {
                    let mut e = 0.0;
                    for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                        for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                            e += v[yy * w + xx];
                        }
                    }
                    assert!((s[y * w + x] - e).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let (w, h) = (48, 40);
        let reference = camera(w, h, [0.0, 0.0, 0.0]);
        let source = camera(w, h, [0.35, 0.1, 0.0]);
        let (grey_i, grey_j) = (render_plane(&reference, 3.0), render_plane(&source, 3.0));
        let mut rng = comvs_core::random::Rng::new(11);
        let bumps: Vec<f64> = (0..36).map(|_| (rng.f64() - 0.5) * 0.3).collect();
        let (positions, triangles) = grid(6, 1.6, 3.0, |i, j| bumps[j * 6 + i]);
        // Visibility fixed at the start, as within one refinement step.
        let ri = rasterize(&reference, &to_camera(&reference, &positions), &triangles);
        let rj = rasterize(&source, &to_camera(&source, &positions), &triangles);
        let params = PhotoParams {
            window_radius: 2,
            min_variance: 1e-5,
            occlusion_tolerance: 0.05,
        };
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
        let energy = |p: &[Vec3]| pair_term(p, &triangles, li, lj, &params, None).energy;
        let mut g = VertexGradient::new(positions.len());
        let term = pair_term(&positions, &triangles, li, lj, &params, Some(&mut g));
        assert!(term.windows > 300, "{term:?}");
        let h_step = 1e-5;
        let mut checked = 0;
        for v in [7, 8, 14, 15, 20, 21, 27] {
            for c in 0..3 {
                let mut plus = positions.clone();
                plus[v][c] += h_step;
                let mut minus = positions.clone();
                minus[v][c] -= h_step;
                let fd = (energy(&plus) - energy(&minus)) / (2.0 * h_step);
                let an = g.grad[v][c];
                let scale = g.grad[v].iter().map(|x| x.abs()).fold(0.0, f64::max);
                assert!(
                    (fd - an).abs() <= 0.03 * scale + 1e-6,
                    "vertex {v} axis {c}: analytic {an}, finite differences {fd}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 21);
        // The true plane scores better than the bumpy one.
        let (flat, _) = grid(6, 1.6, 3.0, |_, _| 0.0);
        let flat_term = pair_term(&flat, &triangles, li, lj, &params, None);
        assert!(flat_term.energy / (flat_term.windows as f64) < term.energy / term.windows as f64);
    }
}
