//! Remeshing between the refinement's scales (ARCHITECTURE.md, "Mesh refinement"): edges
//! longer than `max_edge_px` pixels are split at their midpoints and edges shorter than
//! `min_edge_px` are collapsed, so the faces' size follows the images' resolution. An
//! edge's length in pixels is its length over the pixel footprint at its midpoint (camera
//! depth / focal length, in the view that sees the vertex sharpest).
//!
//! Both operations keep an oriented 2-manifold: a split replaces each face on the edge by
//! two with the same orientation; a collapse is done only when the link condition holds
//! (the two ends share exactly the neighbours opposite the edge), it would not join two
//! boundary vertices through the interior, and no face around it flips or degenerates.
//! Collapses within one pass touch disjoint neighbourhoods.

use comvs_core::geometry::Vec3;

use super::Surface;
use super::photo::unit_normal;
use super::regularity::neighbours;
use crate::mesh::clean::{edge_key, triangle_edge_faces};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RemeshStats {
    pub splits: usize,
    pub collapses: usize,
}

/// Splits then collapses by the per-vertex pixel footprint `footprint` (world length of a
/// pixel, `f64::INFINITY` where no view sees the vertex: such edges are left alone).
pub fn remesh(
    s: &mut Surface,
    footprint: impl Fn(Vec3) -> f64,
    max_edge_px: f64,
    min_edge_px: f64,
) -> RemeshStats {
    let mut stats = RemeshStats::default();
    if max_edge_px > 0.0 {
        for _ in 0..4 {
            let n = split_long_edges(s, &footprint, max_edge_px);
            stats.splits += n;
            if n == 0 {
                break;
            }
        }
    }
    if min_edge_px > 0.0 {
        for _ in 0..4 {
            let n = collapse_short_edges(s, &footprint, min_edge_px);
            stats.collapses += n;
            if n == 0 {
                break;
            }
        }
    }
    stats
}

fn pixels(s: &Surface, footprint: &impl Fn(Vec3) -> f64, a: u32, b: u32) -> f64 {
    let (p, q) = (s.positions[a as usize], s.positions[b as usize]);
    let mid = [
        (p[0] + q[0]) / 2.0,
        (p[1] + q[1]) / 2.0,
        (p[2] + q[2]) / 2.0,
    ];
    let len = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
    let f = footprint(mid);
    if f.is_finite() && f > 0.0 {
        len / f
    } else {
        f64::NAN
    }
}

/// The colour of a new vertex between two (rounded half up).
fn mean_colour(a: [u8; 3], b: [u8; 3]) -> [u8; 3] {
    [0, 1, 2].map(|c| (a[c] as u16 + b[c] as u16).div_ceil(2) as u8)
}

/// One pass: the longest edges first, each face split at most once.
fn split_long_edges(s: &mut Surface, footprint: &impl Fn(Vec3) -> f64, max_px: f64) -> usize {
    let edges = triangle_edge_faces(&s.triangles);
    let mut long: Vec<((u32, u32), f64)> = edges
        .keys()
        .map(|&(a, b)| ((a, b), pixels(s, footprint, a, b)))
        .filter(|&(_, px)| px > max_px)
        .collect();
    long.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    let mut touched = vec![false; s.triangles.len()];
    let mut replaced: Vec<Option<[[u32; 3]; 2]>> = vec![None; s.triangles.len()];
    let mut splits = 0;
    for ((a, b), _) in long {
        let faces = &edges[&(a, b)];
        if faces.iter().any(|&f| touched[f as usize]) {
            continue;
        }
        let (p, q) = (s.positions[a as usize], s.positions[b as usize]);
        let m = s.positions.len() as u32;
        s.positions.push([
            (p[0] + q[0]) / 2.0,
            (p[1] + q[1]) / 2.0,
            (p[2] + q[2]) / 2.0,
        ]);
        s.colors
            .push(mean_colour(s.colors[a as usize], s.colors[b as usize]));
        for &f in faces {
            let t = s.triangles[f as usize];
            // Rotate so the edge runs t[0] → t[1] in the face's own order.
            let k = (0..3)
                .find(|&k| edge_key(t[k], t[(k + 1) % 3]) == (a, b))
                .expect("the face has the edge");
            let (x, y, z) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            replaced[f as usize] = Some([[x, m, z], [m, y, z]]);
            touched[f as usize] = true;
        }
        splits += 1;
    }
    if splits > 0 {
        let mut out = Vec::with_capacity(s.triangles.len() + 2 * splits);
        for (t, r) in s.triangles.iter().zip(&replaced) {
            match r {
                Some(two) => out.extend_from_slice(two),
                None => out.push(*t),
            }
        }
        s.triangles = out;
    }
    splits
}

/// One pass: the shortest edges first, neighbourhoods disjoint.
fn collapse_short_edges(s: &mut Surface, footprint: &impl Fn(Vec3) -> f64, min_px: f64) -> usize {
    let edges = triangle_edge_faces(&s.triangles);
    let nb = neighbours(s.positions.len(), &s.triangles);
    let mut vertex_faces: Vec<Vec<u32>> = vec![Vec::new(); s.positions.len()];
    for (f, t) in s.triangles.iter().enumerate() {
        for &v in t {
            vertex_faces[v as usize].push(f as u32);
        }
    }
    let boundary_vertex = {
        let mut b = vec![false; s.positions.len()];
        for (&(x, y), f) in &edges {
            if f.len() == 1 {
                b[x as usize] = true;
                b[y as usize] = true;
            }
        }
        b
    };
    let mut short: Vec<((u32, u32), f64)> = edges
        .keys()
        .map(|&(a, b)| ((a, b), pixels(s, footprint, a, b)))
        .filter(|&(_, px)| px < min_px)
        .collect();
    short.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    let mut locked = vec![false; s.positions.len()];
    let mut target: Vec<u32> = (0..s.positions.len() as u32).collect();
    let mut collapses = 0;
    for ((a, b), _) in short {
        if locked[a as usize] || locked[b as usize] {
            continue;
        }
        let faces = &edges[&(a, b)];
        if faces.len() > 2 {
            continue;
        }
        // Link condition: the common neighbours are exactly the faces' opposite vertices.
        let common = nb[a as usize]
            .iter()
            .filter(|v| nb[b as usize].binary_search(v).is_ok())
            .count();
        if common != faces.len() {
            continue;
        }
        if faces.len() == 2 && boundary_vertex[a as usize] && boundary_vertex[b as usize] {
            continue;
        }
        let (p, q) = (s.positions[a as usize], s.positions[b as usize]);
        let mid = [
            (p[0] + q[0]) / 2.0,
            (p[1] + q[1]) / 2.0,
            (p[2] + q[2]) / 2.0,
        ];
        // No surviving face around a or b may flip or degenerate.
        let ok = vertex_faces[a as usize]
            .iter()
            .chain(&vertex_faces[b as usize])
            .filter(|f| !faces.contains(f))
            .all(|&f| {
                let t = s.triangles[f as usize];
                let before = unit_normal(t.map(|v| s.positions[v as usize]));
                let after = unit_normal(t.map(|v| {
                    if v == a || v == b {
                        mid
                    } else {
                        s.positions[v as usize]
                    }
                }));
                let d = before[0] * after[0] + before[1] * after[1] + before[2] * after[2];
                d > 0.2
            });
        if !ok {
            continue;
        }
        for &v in nb[a as usize].iter().chain(&nb[b as usize]) {
            locked[v as usize] = true;
        }
        locked[a as usize] = true;
        locked[b as usize] = true;
        s.positions[a as usize] = mid;
        s.colors[a as usize] = mean_colour(s.colors[a as usize], s.colors[b as usize]);
        target[b as usize] = a;
        collapses += 1;
    }
    if collapses > 0 {
        s.triangles = s
            .triangles
            .iter()
            .map(|t| t.map(|v| target[v as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        s.compact();
    }
    collapses
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::clean::manifold_problems;

    fn sphere(subdivisions: usize) -> Surface {
        // An octahedron subdivided and pushed onto the unit sphere.
        let mut s = super::super::octahedron(100);
        for _ in 0..subdivisions {
            remesh(&mut s, |_| 1e-9, 1.0, 0.0);
            for p in &mut s.positions {
                let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                *p = p.map(|c| c / l);
            }
        }
        s
    }

    #[test]
    fn splitting_and_collapsing_keep_a_closed_manifold() {
        let mut s = sphere(3);
        assert!(manifold_problems(&s.to_mesh()).is_empty());
        let faces = s.triangles.len();
        assert!(faces > 200, "{faces}");
        let lengths = |s: &Surface| {
            let mut l: Vec<f64> = triangle_edge_faces(&s.triangles)
                .keys()
                .map(|&(a, b)| pixels(s, &|_| 1.0, a, b))
                .collect();
            l.sort_by(f64::total_cmp);
            l
        };
        // Footprint 1: lengths in pixels are world lengths. Split the longest edges.
        let l = lengths(&s);
        let before = s.triangles.len();
        let stats = remesh(&mut s, |_| 1.0, 0.9 * l[l.len() - 1], 0.0);
        assert!(stats.splits > 0, "{stats:?}");
        assert!(manifold_problems(&s.to_mesh()).is_empty());
        assert_eq!(s.triangles.len(), before + 2 * stats.splits);
        // Collapse the shorter half of the edges (repeatedly), still closed and oriented.
        let l = lengths(&s);
        let stats = remesh(&mut s, |_| 1.0, 0.0, l[l.len() / 2]);
        assert!(stats.collapses > 10, "{stats:?}");
        let problems = manifold_problems(&s.to_mesh());
        assert!(problems.is_empty(), "{problems:?}");
        assert!(crate::mesh::clean::is_watertight(&s.to_mesh()));
        // Orientation: every normal still points outward.
        for t in &s.triangles {
            let n = unit_normal(t.map(|v| s.positions[v as usize]));
            let c = s.positions[t[0] as usize];
            assert!(n[0] * c[0] + n[1] * c[1] + n[2] * c[2] > 0.0);
        }
        // An unseen surface is left alone.
        let faces = s.triangles.len();
        assert_eq!(
            remesh(&mut s, |_| f64::INFINITY, 1.0, 0.5),
            RemeshStats::default()
        );
        assert_eq!(s.triangles.len(), faces);
    }
}
