//! The refinement's regularity term: a thin-plate step with the umbrella operator
//! (ARCHITECTURE.md, "Mesh refinement").
//!
//! U(v) = mean of v's neighbours − v. The thin-plate energy ½ Σ |U(v)|² has (for the
//! umbrella discretisation) the gradient U²(v) = mean of U over v's neighbours − U(v); one
//! step moves every vertex by −λ·U²(v). It removes the faceting and the points' noise that
//! the graph cut leaves (a spike has a large U), keeps planes and constant curvature (U² = 0
//! there) and, unlike plain Laplacian smoothing, does not shrink a sphere to a point.

use comvs_core::geometry::Vec3;

/// Each vertex's neighbours (sorted, unique).
pub fn neighbours(vertices: usize, triangles: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut n: Vec<Vec<u32>> = vec![Vec::new(); vertices];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            n[a as usize].push(b);
            n[b as usize].push(a);
        }
    }
    for v in &mut n {
        v.sort_unstable();
        v.dedup();
    }
    n
}

/// U(v) for every vertex (zero for an isolated one).
pub fn umbrella(positions: &[Vec3], neighbours: &[Vec<u32>]) -> Vec<Vec3> {
    positions
        .iter()
        .zip(neighbours)
        .map(|(p, nb)| {
            if nb.is_empty() {
                return [0.0; 3];
            }
            let mut m = [0.0; 3];
            for &u in nb {
                for c in 0..3 {
                    m[c] += positions[u as usize][c];
                }
            }
            let k = nb.len() as f64;
            [m[0] / k - p[0], m[1] / k - p[1], m[2] / k - p[2]]
        })
        .collect()
}

/// Vertices on an edge that only one face has: the mesh's open boundary.
pub fn boundary_vertices(vertices: usize, triangles: &[[u32; 3]]) -> Vec<bool> {
    let mut edges: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut out = vec![false; vertices];
    for ((a, b), n) in edges {
        if n == 1 {
            out[a as usize] = true;
            out[b as usize] = true;
        }
    }
    out
}

/// −λ·U²(v) for every vertex: the thin-plate step. Vertices flagged in `fixed` (the open
/// boundary: their neighbours all lie on one side, so U would pull the border inward and
/// shrink the surface) do not move.
pub fn thin_plate_step(
    positions: &[Vec3],
    neighbours: &[Vec<u32>],
    fixed: &[bool],
    lambda: f64,
) -> Vec<Vec3> {
    let u = umbrella(positions, neighbours);
    let u2 = umbrella(&u, neighbours);
    u2.into_iter()
        .zip(fixed)
        .map(|(d, &f)| if f { [0.0; 3] } else { d.map(|c| -lambda * c) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spike_flattens_and_a_plane_stays() {
        let (mut p, t) = super::super::photo::tests::grid(7, 1.0, 0.0, |_, _| 0.0);
        let nb = neighbours(p.len(), &t);
        let fixed = boundary_vertices(p.len(), &t);
        assert_eq!(
            fixed.iter().filter(|&&b| b).count(),
            24,
            "7 × 7 grid: 24 on the border"
        );
        // A plane (even tilted) has U² = 0 at interior vertices.
        for q in &mut p {
            q[2] = 0.3 * q[0] + 0.2 * q[1];
        }
        let step = thin_plate_step(&p, &nb, &fixed, 0.1);
        let interior = 3 * 7 + 3;
        assert!(
            step[interior].iter().all(|c| c.abs() < 1e-12),
            "{:?}",
            step[interior]
        );
        // A spike moves back toward its neighbours.
        p[interior][2] += 1.0;
        let before = p[interior][2];
        for _ in 0..50 {
            let s = thin_plate_step(&p, &nb, &fixed, 0.1);
            for (q, d) in p.iter_mut().zip(&s) {
                for c in 0..3 {
                    q[c] += d[c];
                }
            }
        }
        let plane = 0.3 * p[interior][0] + 0.2 * p[interior][1];
        assert!((p[interior][2] - plane).abs() < 0.3 * (before - plane).abs());
    }
}
