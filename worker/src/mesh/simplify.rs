//! Simplification of a finished mesh: an error bound (`mesh.simplify_error`), then a face
//! budget (`mesh.max_faces`), both with meshoptimizer's quadric edge-collapse simplifier.
//!
//! The error bound collapses edges while the geometric deviation stays below a fraction of
//! the mesh's extent: a graph cut's mesh has a vertex per fused point, so a flat wall seen at
//! 2 px per point carries hundreds of faces where two would do (on monastery a fifth of the
//! faces keep the same accuracy, README "Compact meshes"). Colours do not count in that
//! error (a textured wall would keep every face). The budget then collapses further, with
//! the vertex colours as weighted attributes so colour boundaries stay where they were.
//!
//! The simplifier (`meshopt_simplifyWithUpdate`) collapses edges and moves each vertex it
//! keeps, position and colour, to where it best stands for the faces collapsed into it; the
//! normals are recomputed. It keeps the topology, and so can stop above the budget (a mesh
//! of many tiny components); then a second pass may remove whole components, and should
//! that not do, the "sloppy" simplifier (vertex clustering, which reaches any count)
//! finishes the job with the cleaning's non-manifold repair behind it.

use std::time::Instant;

use comvs_core::data::mesh::DEFAULT_COLOR;
use meshopt::SimplifyOptions;
use serde::{Deserialize, Serialize};

use super::Mesh;
use super::clean::{remove_non_manifold, split_non_manifold_vertices};

/// Weight of each colour channel (0–1) against the geometric error, which meshoptimizer
/// measures relative to the mesh's extent: a colour step of 0.1 counts like a deviation of
/// 5 % of the extent, so faces are collapsed within flat-coloured regions first.
const COLOR_WEIGHT: f32 = 0.5;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SimplifyStats {
    pub max_faces: usize,
    /// The error bound, relative to the mesh's extent (0: none).
    #[serde(default)]
    pub max_error: f32,
    /// Faces after the error-bounded pass (before the budget's).
    #[serde(default)]
    pub faces_within_error: usize,
    pub faces_before: usize,
    pub faces_after: usize,
    pub vertices_before: usize,
    pub vertices_after: usize,
    /// meshoptimizer's estimate of the error of the result (geometric deviation and weighted
    /// colour difference), relative to the mesh's extent; 0 when nothing was simplified.
    pub error: f32,
    /// The same in scene units (× meshoptimizer's scale of the mesh).
    pub error_scene_units: f32,
    /// Whether the simplifier stopped above the budget (the topology of many small
    /// components), so a second pass removed whole components.
    pub pruned: bool,
    /// Whether that still left too many faces, so vertex clustering (meshoptimizer's sloppy
    /// simplifier, which ignores the topology) had to finish.
    pub sloppy: bool,
    pub seconds: f64,
}

impl SimplifyStats {
    /// "simplified 5247 → 4390 faces within 0.05 % of the extent" for a summary line; None
    /// when no face went.
    pub fn summary(&self) -> Option<String> {
        if self.faces_after == self.faces_before {
            return None;
        }
        let mut how = Vec::new();
        if self.max_error > 0.0 {
            // Rounded in f64: f32's 0.0005 × 100 prints as 0.050000004.
            let percent = (self.max_error as f64 * 1e8).round() / 1e6;
            how.push(format!("within {percent} % of the extent"));
        }
        if self.max_faces > 0 {
            how.push(format!("to a budget of {}", self.max_faces));
        }
        Some(format!(
            "simplified {} → {} faces {}",
            self.faces_before,
            self.faces_after,
            how.join(", then ")
        ))
    }

    /// `line` (a stage's summary line), followed by "; " and [`Self::summary`] when `stats`
    /// says the mesh was simplified.
    pub fn append_to(line: String, stats: Option<&SimplifyStats>) -> String {
        match stats.and_then(SimplifyStats::summary) {
            Some(simplified) => format!("{line}; {simplified}"),
            None => line,
        }
    }
}

/// The vertex colours as meshoptimizer's attributes: RGB in 0–1, [`DEFAULT_COLOR`] where
/// the mesh has none.
fn color_attributes(mesh: &Mesh) -> Vec<f32> {
    (0..mesh.positions.len())
        .flat_map(|i| {
            mesh.colors
                .get(i)
                .copied()
                .unwrap_or(DEFAULT_COLOR)
                .map(|c| c as f32 / 255.0)
        })
        .collect()
}

/// One pass of meshoptimizer's quadric collapse over `indices` (truncated to those kept),
/// moving the kept vertices' positions and colours: down to `target` indices or until the
/// error, relative to the extent, would pass `max_error`, with the colours weighted by
/// `color_weight`. Returns the error reached.
fn collapse(
    indices: &mut Vec<u32>,
    positions: &mut [[f32; 3]],
    colors: &mut [f32],
    color_weight: f32,
    target: usize,
    max_error: f32,
    options: SimplifyOptions,
) -> f32 {
    let mut error = 0.0f32;
    let kept = meshopt::simplify_with_update(
        indices,
        positions,
        colors,
        &[color_weight; 3],
        3 * std::mem::size_of::<f32>(),
        None,
        target,
        max_error,
        options,
        Some(&mut error),
    );
    indices.truncate(kept);
    error
}

/// Simplifies `mesh`: collapses edges while the geometric deviation stays within
/// `max_error` × the mesh's extent (0: no bound), then down to at most `max_faces` triangles
/// (0: no budget). A mesh within both is left as it is. Colours stay per vertex; unused
/// vertices are dropped and normals recomputed.
pub fn simplify(mesh: &mut Mesh, max_faces: usize, max_error: f32) -> SimplifyStats {
    let t0 = Instant::now();
    let mut stats = SimplifyStats {
        max_faces,
        max_error,
        faces_before: mesh.triangles.len(),
        faces_within_error: mesh.triangles.len(),
        faces_after: mesh.triangles.len(),
        vertices_before: mesh.positions.len(),
        vertices_after: mesh.positions.len(),
        ..Default::default()
    };
    let over_budget = max_faces > 0 && mesh.triangles.len() > max_faces;
    if !(max_error > 0.0 || over_budget) || mesh.triangles.is_empty() {
        return stats;
    }
    let scale = meshopt::simplify_scale_decoder(&mesh.positions);
    let mut indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let mut colors = color_attributes(mesh);
    let mut error = 0.0f32;
    if max_error > 0.0 {
        // Geometry only: the colours (weight 0) stay those of the vertices kept.
        error = collapse(
            &mut indices,
            &mut mesh.positions,
            &mut colors,
            0.0,
            0,
            max_error,
            SimplifyOptions::empty(),
        );
        stats.faces_within_error = indices.len() / 3;
    }
    let target = if max_faces > 0 {
        max_faces * 3
    } else {
        usize::MAX
    };
    // No error limit: the budget is the target. The vertices kept move, position and colour,
    // to where they best stand for the faces collapsed into them. When the topology stops the
    // collapses short of the budget, a second pass may remove whole components (prune).
    for options in [SimplifyOptions::empty(), SimplifyOptions::Prune] {
        if indices.len() <= target {
            break;
        }
        stats.pruned = options.contains(SimplifyOptions::Prune);
        let e = collapse(
            &mut indices,
            &mut mesh.positions,
            &mut colors,
            COLOR_WEIGHT,
            target,
            f32::MAX,
            options,
        );
        error = error.max(e);
    }
    mesh.colors = colors
        .chunks_exact(3)
        .map(|c| [0, 1, 2].map(|k| (c[k] * 255.0).round().clamp(0.0, 255.0) as u8))
        .collect();
    mesh.triangles = indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    if max_faces > 0 && mesh.triangles.len() > max_faces {
        stats.sloppy = true;
        error = error.max(cluster_to_budget(mesh, max_faces));
    } else {
        // Collapses can fold two faces onto a third's edge (an edge of four faces on real
        // meshes, a few hundred in 100 k); the cleaning's repair only removes faces or splits
        // vertices, so the budget holds.
        remove_non_manifold(mesh);
        split_non_manifold_vertices(mesh);
    }
    mesh.compact();
    mesh.compute_normals();
    stats.faces_after = mesh.triangles.len();
    stats.vertices_after = mesh.positions.len();
    stats.error = error;
    stats.error_scene_units = error * scale;
    stats.seconds = t0.elapsed().as_secs_f64();
    stats
}

/// meshoptimizer's sloppy simplifier (vertex clustering: it reaches any count but ignores
/// the topology) down to `max_faces`, then the cleaning's non-manifold repair, which only
/// removes faces or splits vertices, so the budget holds. Returns the relative error.
fn cluster_to_budget(mesh: &mut Mesh, max_faces: usize) -> f32 {
    let indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let mut error = 0.0f32;
    let result = meshopt::simplify_sloppy_decoder(
        &indices,
        &mesh.positions,
        max_faces * 3,
        f32::MAX,
        Some(&mut error),
    );
    mesh.triangles = result.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    remove_non_manifold(mesh);
    split_non_manifold_vertices(mesh);
    error
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::FixedMap;
    use crate::mesh::clean::{edge_faces, manifold_problems};

    /// An icosahedron subdivided `levels` times onto the unit sphere (20·4^levels faces),
    /// coloured by height: red rises with z, blue falls.
    fn sphere(levels: usize) -> Mesh {
        let t = (1.0 + 5f32.sqrt()) / 2.0;
        let mut positions: Vec<[f32; 3]> = [
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ]
        .into_iter()
        .map(unit)
        .collect();
        let mut triangles: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..levels {
            let mut mid: FixedMap<(u32, u32), u32> = FixedMap::default();
            let mut midpoint = |a: u32, b: u32, positions: &mut Vec<[f32; 3]>| {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    let (p, q) = (positions[a as usize], positions[b as usize]);
                    positions.push(unit([0, 1, 2].map(|k| p[k] + q[k])));
                    positions.len() as u32 - 1
                })
            };
            let mut next = Vec::with_capacity(triangles.len() * 4);
            for [a, b, c] in triangles {
                let ab = midpoint(a, b, &mut positions);
                let bc = midpoint(b, c, &mut positions);
                let ca = midpoint(c, a, &mut positions);
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            triangles = next;
        }
        let colors = positions
            .iter()
            .map(|p| {
                let r = ((p[2] + 1.0) / 2.0 * 255.0).round() as u8;
                [r, 128, 255 - r]
            })
            .collect();
        let mut m = Mesh {
            positions,
            normals: Vec::new(),
            colors,
            triangles,
        };
        m.compute_normals();
        m
    }

    fn unit(p: [f32; 3]) -> [f32; 3] {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        p.map(|c| c / l)
    }

    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn a_fine_sphere_is_brought_within_the_budget_and_stays_a_coloured_sphere() {
        let mut mesh = sphere(5);
        assert_eq!(mesh.triangles.len(), 20_480);
        assert!(manifold_problems(&mesh).is_empty());
        let stats = simplify(&mut mesh, 2_000, 0.0);
        let faces = mesh.triangles.len();
        assert!((1_500..=2_000).contains(&faces), "{stats:?}");
        assert_eq!(stats.faces_after, faces);
        assert_eq!(stats.faces_before, 20_480);
        assert_eq!(stats.vertices_after, mesh.positions.len());
        assert!(!stats.sloppy, "{stats:?}");
        assert!(stats.error > 0.0 && stats.error.is_finite(), "{stats:?}");
        let problems = manifold_problems(&mesh);
        assert!(problems.is_empty(), "{problems:?}");
        // A closed sphere keeps Euler characteristic 2: V − E + F = V − F/2 = 2.
        assert_eq!(mesh.positions.len() as i64 - faces as i64 / 2, 2);
        assert_eq!(mesh.colors.len(), mesh.positions.len());
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        for (i, p) in mesh.positions.iter().enumerate() {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.0).abs() < 0.02, "vertex {i} at radius {r}");
            // Normals point outwards.
            let n = mesh.normals[i];
            assert!(n[0] * p[0] + n[1] * p[1] + n[2] * p[2] > 0.9, "normal {i}");
        }
        // The faces still cover the sphere: their area is close to 4π, and no face cuts deep.
        let mut area = 0.0;
        for t in &mesh.triangles {
            let c = mesh.triangle_cross(t);
            area += (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() / 2.0;
            let p = t.map(|i| mesh.positions[i as usize]);
            let centroid = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) as f64 / 3.0);
            let r = centroid.iter().map(|c| c * c).sum::<f64>().sqrt();
            assert!(r > 0.95, "a face's centroid at radius {r}");
        }
        let sphere_area = 4.0 * std::f64::consts::PI;
        assert!((area / sphere_area - 1.0).abs() < 0.03, "area {area}");
        // The colours went with their vertices: red still follows height.
        let z: Vec<f64> = mesh.positions.iter().map(|p| p[2] as f64).collect();
        let red: Vec<f64> = mesh.colors.iter().map(|c| c[0] as f64).collect();
        let blue: Vec<f64> = mesh.colors.iter().map(|c| c[2] as f64).collect();
        assert!(correlation(&z, &red) > 0.99);
        assert!(correlation(&z, &blue) < -0.99);
    }

    #[test]
    fn a_mesh_within_the_budget_or_without_one_is_unchanged() {
        let original = sphere(2);
        for budget in [0, 320, 321, 1_000_000] {
            let mut mesh = original.clone();
            let stats = simplify(&mut mesh, budget, 0.0);
            assert_eq!(mesh, original, "budget {budget}");
            assert_eq!(stats.faces_after, stats.faces_before);
            assert_eq!(stats.vertices_after, stats.vertices_before);
            assert_eq!(stats.error, 0.0);
            assert_eq!(stats.summary(), None);
        }
        let mut small = sphere(2);
        let stats = simplify(&mut small, 319, 0.0);
        assert!(
            stats.faces_after <= 319 && stats.faces_after > 200,
            "{stats:?}"
        );
    }

    /// A flat n × n grid of unit side on z = 0 (2n² faces), every vertex a random colour.
    fn flat_grid(n: u32) -> Mesh {
        grid(n, 7, 0.0)
    }

    /// An n × n grid of unit side (2n² faces), each vertex at a random height in
    /// ±`roughness` / 2 and of a random colour.
    fn grid(n: u32, seed: u64, roughness: f32) -> Mesh {
        let mut rng = comvs_core::random::Rng::new(seed);
        let mut mesh = Mesh::default();
        for y in 0..=n {
            for x in 0..=n {
                let z = roughness * ((rng.next_u64() % 1024) as f32 / 1023.0 - 0.5);
                mesh.positions
                    .push([x as f32 / n as f32, y as f32 / n as f32, z]);
                mesh.colors
                    .push([0, 1, 2].map(|_| (rng.next_u64() % 256) as u8));
            }
        }
        let v = |x: u32, y: u32| y * (n + 1) + x;
        for y in 0..n {
            for x in 0..n {
                mesh.triangles.push([v(x, y), v(x + 1, y), v(x + 1, y + 1)]);
                mesh.triangles.push([v(x, y), v(x + 1, y + 1), v(x, y + 1)]);
            }
        }
        mesh.compute_normals();
        mesh
    }

    fn area(mesh: &Mesh) -> f64 {
        mesh.triangles
            .iter()
            .map(|t| {
                let c = mesh.triangle_cross(t);
                (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() / 2.0
            })
            .sum()
    }

    #[test]
    fn the_error_bound_collapses_a_flat_textured_grid_and_keeps_its_outline() {
        let mut mesh = flat_grid(40);
        assert_eq!(mesh.triangles.len(), 3_200);
        let stats = simplify(&mut mesh, 0, 1e-3);
        // Colours do not count: a random texture does not stop the collapses.
        assert!(mesh.triangles.len() < 400, "{stats:?}");
        assert_eq!(stats.faces_after, mesh.triangles.len());
        assert!(stats.faces_within_error <= stats.faces_before, "{stats:?}");
        assert!(stats.error <= 1e-3, "{stats:?}");
        assert!(manifold_problems(&mesh).is_empty());
        // Still the unit square: flat, the same outline, the same area.
        assert!((area(&mesh) - 1.0).abs() < 1e-4, "area {}", area(&mesh));
        for p in &mesh.positions {
            assert!(
                p[2].abs() < 1e-6 && (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1])
            );
        }
        for corner in [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]] {
            assert!(
                mesh.positions
                    .iter()
                    .any(|p| p[0] == corner[0] && p[1] == corner[1]),
                "corner {corner:?} kept"
            );
        }
        assert_eq!(mesh.colors.len(), mesh.positions.len());
    }

    #[test]
    fn the_error_bound_keeps_a_sphere_within_it_and_a_budget_goes_further() {
        let bound = 1e-3;
        let mut mesh = sphere(5);
        let stats = simplify(&mut mesh, 0, bound);
        let faces = mesh.triangles.len();
        assert!(faces < 20_480 / 2 && faces > 200, "{stats:?}");
        assert!(stats.error > 0.0 && stats.error <= bound, "{stats:?}");
        assert!(manifold_problems(&mesh).is_empty());
        assert_eq!(
            mesh.positions.len() as i64 - faces as i64 / 2,
            2,
            "still a sphere"
        );
        // meshoptimizer's extent is the bounding box's side, 2: the bound is 0.002 here.
        let tolerance = 2.0 * bound * 2.0;
        for p in &mesh.positions {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.0).abs() < tolerance, "vertex at radius {r}");
        }
        for t in &mesh.triangles {
            let p = t.map(|i| mesh.positions[i as usize]);
            let c = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) / 3.0);
            let r = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            assert!(r > 1.0 - 2.0 * tolerance, "a face's centroid at radius {r}");
        }
        // A budget below what the bound left takes it further.
        let mut both = sphere(5);
        let s = simplify(&mut both, 300, bound);
        assert_eq!(s.faces_within_error, faces);
        assert_eq!(
            s.summary().unwrap(),
            format!(
                "simplified 20480 → {} faces within 0.1 % of the extent, then to a budget of 300",
                both.triangles.len()
            )
        );
        assert!(
            both.triangles.len() <= 300 && both.triangles.len() > 150,
            "{s:?}"
        );
        assert!(manifold_problems(&both).is_empty());
    }

    /// `count` separate tetrahedra in a grid, 3 apart.
    fn tetrahedra(count: u32) -> Mesh {
        let mut mesh = Mesh::default();
        for k in 0..count {
            let o = [(k % 20) as f32 * 3.0, (k / 20) as f32 * 3.0, 0.0];
            let base = mesh.positions.len() as u32;
            for d in [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ] {
                mesh.positions.push([0, 1, 2].map(|i| o[i] + d[i]));
                mesh.colors.push([k as u8, 0, 0]);
            }
            for t in [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]] {
                mesh.triangles.push(t.map(|i| base + i));
            }
        }
        mesh.compute_normals();
        mesh
    }

    #[test]
    fn many_small_components_are_still_brought_within_the_budget() {
        // 400 tetrahedra: 300 faces leave fewer than one per component, so whole components
        // go (meshoptimizer collapses a tetrahedron to a flat pair of faces, then to nothing).
        let mut mesh = tetrahedra(400);
        let stats = simplify(&mut mesh, 300, 0.0);
        assert!(mesh.triangles.len() <= 300, "{stats:?}");
        assert!(mesh.triangles.len() >= 200, "{stats:?}");
        assert!(!stats.sloppy, "{stats:?}");
        assert_eq!(stats.faces_after, mesh.triangles.len());
        assert!(manifold_problems(&mesh).is_empty());

        // The last resort, clustering, reaches any budget and leaves a manifold.
        let mut mesh = tetrahedra(400);
        cluster_to_budget(&mut mesh, 300);
        assert!(mesh.triangles.len() <= 300, "{}", mesh.triangles.len());
        let problems = manifold_problems(&mesh);
        assert!(problems.is_empty(), "{problems:?}");
    }
    /// Edges of more than two faces that meshoptimizer's collapses leave in `mesh` with the
    /// arguments `simplify` passes it (the error-bound pass, or the budget pass), before any
    /// repair.
    fn folds_left_by_meshoptimizer(mesh: &Mesh, max_faces: usize, max_error: f32) -> usize {
        let mut folded = mesh.clone();
        let mut colors = color_attributes(mesh);
        let mut indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
        let (weight, target, error) = if max_faces > 0 {
            (COLOR_WEIGHT, max_faces * 3, f32::MAX)
        } else {
            (0.0, 0, max_error)
        };
        collapse(
            &mut indices,
            &mut folded.positions,
            &mut colors,
            weight,
            target,
            error,
            SimplifyOptions::empty(),
        );
        folded.triangles = indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        edge_faces(&folded).values().filter(|f| f.len() > 2).count()
    }

    #[test]
    fn faces_folded_onto_an_edge_by_the_collapses_are_repaired_on_both_paths() {
        // Rough heightfields, where the collapses fold two faces onto a third's edge as they
        // do on real graph-cut meshes (README, "Compact meshes").
        for (max_faces, max_error) in [(1_440, 0.0), (0, 0.01)] {
            let mut folds = 0;
            for seed in 1..=6 {
                let mut mesh = grid(60, seed, if max_faces > 0 { 0.2 } else { 0.02 });
                folds += folds_left_by_meshoptimizer(&mesh, max_faces, max_error);
                let stats = simplify(&mut mesh, max_faces, max_error);
                assert!(stats.faces_after < stats.faces_before / 2, "{stats:?}");
                if max_faces > 0 {
                    assert!(stats.faces_after <= max_faces, "{stats:?}");
                }
                let problems = manifold_problems(&mesh);
                assert!(
                    problems.is_empty(),
                    "seed {seed}, budget {max_faces}, bound {max_error}: {problems:?}"
                );
            }
            // Otherwise this test would check nothing: find rougher fixtures.
            assert!(
                folds > 0,
                "meshoptimizer folded no faces on these grids (budget {max_faces}, bound {max_error})"
            );
        }
    }
}
