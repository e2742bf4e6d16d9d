//! Depth rendering of a mesh in one view: per pixel the nearest face and its camera depth
//! (ARCHITECTURE.md, "Mesh refinement"). It decides visibility: which face a reference
//! pixel sees, and whether a point is occluded in a source view.
//!
//! Pixel (u, v) is sampled at its centre (u + 0.5, v + 0.5). A pixel is covered when its
//! centre lies inside the projected triangle (edges included, either winding); its depth
//! interpolates 1/z linearly on the image, exact for a planar triangle. The nearest face
//! wins, the smaller face index on a tie. Triangles with a vertex closer than `NEAR` to the
//! camera plane are not drawn (no clipping).

use comvs_core::geometry::{Vec3, cross, dot, mat_vec, sub, transpose};
use comvs_core::scene::ViewGeometry;

/// Pixel covered by no face.
pub const NO_FACE: u32 = u32::MAX;

/// Vertices nearer than this (camera z) drop their triangles.
pub const NEAR: f64 = 1e-6;

/// One view's rendering: row-major, `width * height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    pub width: u32,
    pub height: u32,
    pub face: Vec<u32>,
    /// Camera z of the nearest face, 0 where none.
    pub depth: Vec<f32>,
}

impl Raster {
    pub fn covered(&self) -> usize {
        self.face.iter().filter(|&&f| f != NO_FACE).count()
    }
}

/// World points in the camera frame of `view`.
pub fn to_camera(view: &ViewGeometry, positions: &[Vec3]) -> Vec<Vec3> {
    positions.iter().map(|&p| view.pose.to_camera(p)).collect()
}

/// Renders `triangles` (vertices in `view`'s camera frame) into `view`'s pixels.
pub fn rasterize(view: &ViewGeometry, camera: &[Vec3], triangles: &[[u32; 3]]) -> Raster {
    let (w, h) = (view.width as usize, view.height as usize);
    let k = view.intrinsics;
    let mut face = vec![NO_FACE; w * h];
    let mut depth = vec![f64::INFINITY; w * h];
    for (f, t) in triangles.iter().enumerate() {
        let p = t.map(|i| camera[i as usize]);
        if p.iter().any(|q| q[2] < NEAR) {
            continue;
        }
        let s = p.map(|q| [k.fx * q[0] / q[2] + k.cx, k.fy * q[1] / q[2] + k.cy]);
        let area = edge(s[0], s[1], s[2]);
        if area.abs() < 1e-12 {
            continue;
        }
        let (lo_x, hi_x) = span(s.map(|q| q[0]), w);
        let (lo_y, hi_y) = span(s.map(|q| q[1]), h);
        let inv_z = p.map(|q| 1.0 / q[2]);
        for y in lo_y..hi_y {
            for x in lo_x..hi_x {
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let l = [
                    edge(s[1], s[2], c),
                    edge(s[2], s[0], c),
                    edge(s[0], s[1], c),
                ]
                .map(|e| e / area);
                if l.iter().any(|&v| v < 0.0) {
                    continue;
                }
                let z = 1.0 / (l[0] * inv_z[0] + l[1] * inv_z[1] + l[2] * inv_z[2]);
                let i = y * w + x;
                if z < depth[i] || (z == depth[i] && (f as u32) < face[i]) {
                    depth[i] = z;
                    face[i] = f as u32;
                }
            }
        }
    }
    Raster {
        width: view.width,
        height: view.height,
        face,
        depth: depth
            .into_iter()
            .map(|z| if z.is_finite() { z as f32 } else { 0.0 })
            .collect(),
    }
}

/// Twice the signed area of (a, b, c).
fn edge(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Pixels whose centres may fall within [min, max] of `coords`, clamped to `0..n`.
fn span(coords: [f64; 3], n: usize) -> (usize, usize) {
    let lo = coords.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = coords.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let lo = (lo - 0.5).ceil().max(0.0);
    let hi = ((hi - 0.5).floor() + 1.0).min(n as f64);
    if hi <= lo {
        (0, 0)
    } else {
        (lo as usize, hi as usize)
    }
}

/// Where the ray of pixel centre `c` (continuous coordinates) meets the plane of a
/// triangle given in the camera frame: camera z and barycentric coordinates of the
/// point. `None` when the ray runs parallel to the plane.
pub fn ray_plane(view: &ViewGeometry, c: [f64; 2], p: [Vec3; 3]) -> Option<(f64, [f64; 3])> {
    let d = view.intrinsics.unproject(c[0], c[1]);
    let e1 = sub(p[1], p[0]);
    let e2 = sub(p[2], p[0]);
    let n = cross(e1, e2);
    let nd = dot(n, d);
    if nd.abs() < 1e-300 {
        return None;
    }
    let z = dot(n, p[0]) / nd;
    let x = [d[0] * z, d[1] * z, z];
    let nn = dot(n, n);
    let b1 = dot(cross(sub(x, p[0]), e2), n) / nn;
    let b2 = dot(cross(e1, sub(x, p[0])), n) / nn;
    Some((z, [1.0 - b1 - b2, b1, b2]))
}

/// The world direction of pixel centre `c`'s ray, scaled to unit camera z: the world point
/// at camera depth z is `centre + z · ray`.
pub fn world_ray(view: &ViewGeometry, c: [f64; 2]) -> Vec3 {
    let d = view.intrinsics.unproject(c[0], c[1]);
    mat_vec(&transpose(&view.pose.rotation), d)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use comvs_core::geometry::Pose;
    use comvs_core::scene::Intrinsics;

    fn view(w: u32, h: u32) -> ViewGeometry {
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
                translation: [0.0, 0.0, 0.0],
            },
        }
    }

    /// Brute force: every pixel against every face by ray–plane intersection and an inside
    /// test on the barycentric coordinates.
    fn brute(view: &ViewGeometry, cam: &[Vec3], tris: &[[u32; 3]]) -> Vec<(u32, f64)> {
        let mut out = Vec::new();
        for y in 0..view.height {
            for x in 0..view.width {
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let mut best = (NO_FACE, f64::INFINITY);
                for (f, t) in tris.iter().enumerate() {
                    let p = t.map(|i| cam[i as usize]);
                    if let Some((z, b)) = ray_plane(view, c, p)
                        && z > 0.0
                        && b.iter().all(|&v| v >= -1e-9)
                        && z < best.1
                    {
                        best = (f as u32, z);
                    }
                }
                out.push(best);
            }
        }
        out
    }

    /// `n` separate triangles in front of a camera (camera frame), mostly inside its view.
    pub(crate) fn random_triangles(
        rng: &mut comvs_core::random::Rng,
        n: u32,
    ) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut cam = Vec::new();
        let mut tris = Vec::new();
        for f in 0..n {
            let z = 1.0 + rng.f64() * 3.0;
            for _ in 0..3 {
                cam.push([
                    (rng.f64() - 0.5) * z * 1.2,
                    (rng.f64() - 0.5) * z * 1.2,
                    z + (rng.f64() - 0.5) * 0.5,
                ]);
            }
            tris.push([3 * f, 3 * f + 1, 3 * f + 2]);
        }
        (cam, tris)
    }

    #[test]
    fn matches_brute_force_on_random_triangles() {
        let mut rng = comvs_core::random::Rng::new(7);
        for (w, h, n) in [(1, 1, 3), (7, 5, 1), (24, 17, 12), (40, 30, 30)] {
            let v = view(w, h);
            let (cam, tris) = random_triangles(&mut rng, n);
            let r = rasterize(&v, &cam, &tris);
            let b = brute(&v, &cam, &tris);
            let mut differ = 0;
            for (i, &(f, z)) in b.iter().enumerate() {
                if r.face[i] != f {
                    differ += 1; // only on an edge, where both tests are ties
                    continue;
                }
                if f != NO_FACE {
                    assert!(
                        ((r.depth[i] as f64) - z).abs() < 1e-5 * z,
                        "{w}x{h} pixel {i}"
                    );
                }
            }
            assert!(differ * 100 <= b.len().max(100), "{w}x{h}: {differ} differ");
        }
    }

    #[test]
    fn the_nearer_face_wins_and_behind_camera_is_skipped() {
        let v = view(8, 8);
        let cam = vec![
            [-5.0, -5.0, 2.0],
            [5.0, -5.0, 2.0],
            [0.0, 5.0, 2.0],
            [-5.0, -5.0, 1.0],
            [5.0, -5.0, 1.0],
            [0.0, 5.0, 1.0],
            [-5.0, -5.0, -1.0],
            [5.0, -5.0, 0.5],
            [0.0, 5.0, 0.5],
        ];
        let r = rasterize(&v, &cam, &[[0, 1, 2], [3, 4, 5], [6, 7, 8]]);
        let centre = (4 * 8 + 4) as usize;
        assert_eq!(r.face[centre], 1);
        assert!((r.depth[centre] - 1.0).abs() < 1e-6);
    }
}
