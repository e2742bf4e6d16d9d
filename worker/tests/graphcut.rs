//! Graph-cut meshing of points sampled on known closed surfaces with synthetic visibility.

use comvs_core::data::Mesh;
use comvs_core::options::{CleanOptions, GraphCutOptions};
use comvs_core::testing::Rng;
use comvs_worker::mesh::clean::{
    CleanStats, Support, clean, is_watertight, manifold_problems, remove_unsupported,
    split_non_manifold_vertices,
};
use comvs_worker::mesh::graphcut::{GraphCutError, GraphCutStats, graph_cut};

/// Cameras on a larger sphere around the origin.
fn cameras(n: usize, radius: f64) -> Vec<[f64; 3]> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            [radius * r * a.cos(), radius * r * a.sin(), radius * z]
        })
        .collect()
}

/// A point is seen by the cameras on the side its normal faces.
fn visibility(points: &[[f32; 3]], normals: &[[f32; 3]], cams: &[[f64; 3]]) -> Vec<Vec<u32>> {
    points
        .iter()
        .zip(normals)
        .map(|(p, n)| {
            cams.iter()
                .enumerate()
                .filter(|(_, c)| {
                    let d = [c[0] - p[0] as f64, c[1] - p[1] as f64, c[2] - p[2] as f64];
                    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    (d[0] * n[0] as f64 + d[1] * n[1] as f64 + d[2] * n[2] as f64) / l > 0.3
                })
                .map(|(k, _)| k as u32)
                .collect()
        })
        .collect()
}

/// The graph cut with default options and no colours.
fn cut(pts: &[[f32; 3]], vis: &[Vec<u32>], cams: &[[f64; 3]]) -> (Mesh, GraphCutStats) {
    graph_cut(
        pts,
        &vec![[0; 3]; pts.len()],
        vis,
        cams,
        &GraphCutOptions::default(),
    )
    .unwrap()
}

/// The default cleaning, with the samples as support (as `comvs mesh` runs it).
fn clean_supported(mesh: &mut Mesh, pts: &[[f32; 3]], cut: &GraphCutStats) -> CleanStats {
    let support = Support {
        points: pts,
        scale: cut.sigma as f32,
    };
    clean(mesh, &CleanOptions::default(), Some(&support))
}

fn sphere_samples(n: usize, rng: &mut Rng, noise: f64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    while pts.len() < n {
        let v = [
            2.0 * rng.f64() - 1.0,
            2.0 * rng.f64() - 1.0,
            2.0 * rng.f64() - 1.0,
        ];
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if !(1e-3..=1.0).contains(&l) {
            continue;
        }
        let u = v.map(|c| c / l);
        let r = 1.0 + noise * (2.0 * rng.f64() - 1.0);
        pts.push(u.map(|c| (c * r) as f32));
        nrm.push(u.map(|c| c as f32));
    }
    (pts, nrm)
}

fn radial_errors(positions: &[[f32; 3]]) -> (f32, f32) {
    let e: Vec<f32> = positions
        .iter()
        .map(|p| ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 1.0).abs())
        .collect();
    let mean = e.iter().sum::<f32>() / e.len() as f32;
    let max = e.iter().copied().fold(0.0, f32::max);
    (mean, max)
}

#[test]
fn sphere_is_recovered_watertight() {
    let mut rng = Rng::new(2);
    let (pts, nrm) = sphere_samples(3000, &mut rng, 0.002);
    let cams = cameras(24, 4.0);
    let vis = visibility(&pts, &nrm, &cams);
    let colors = vec![[200, 100, 50]; pts.len()];
    let (mut mesh, stats) =
        graph_cut(&pts, &colors, &vis, &cams, &GraphCutOptions::default()).unwrap();
    assert!(
        stats.rays > 10_000 && stats.rays_abandoned == 0,
        "{stats:?}"
    );
    assert!(stats.faces > 4000, "{stats:?}");
    assert!(
        is_watertight(&mesh),
        "raw graph-cut surface of a fully observed sphere is closed"
    );
    let cleaned = clean_supported(&mut mesh, &pts, &stats);
    assert_eq!(cleaned.unsupported_removed, 0, "{cleaned:?}");
    assert!(is_watertight(&mesh));
    assert_eq!(manifold_problems(&mesh), Vec::<String>::new());
    let (mean, max) = radial_errors(&mesh.positions);
    assert!(
        mean < 0.01 && max < 0.05,
        "radial error mean {mean} max {max}"
    );
    // Outward orientation: normals point away from the centre.
    let outward = mesh
        .positions
        .iter()
        .zip(&mesh.normals)
        .filter(|(p, n)| p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0.0)
        .count();
    assert!(outward as f64 > 0.99 * mesh.positions.len() as f64);
    // Compact: about two faces per vertex, vertices no more than the samples.
    assert!(mesh.positions.len() <= pts.len() + 1);
}

#[test]
fn box_is_recovered() {
    let mut rng = Rng::new(3);
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for _ in 0..4000 {
        let face = (rng.next_u64() % 6) as usize;
        let (a, b) = (rng.f64() * 2.0 - 1.0, rng.f64() * 2.0 - 1.0);
        let s = if face.is_multiple_of(2) { 1.0 } else { -1.0 };
        let (p, n) = match face / 2 {
            0 => ([s, a, b], [s, 0.0, 0.0]),
            1 => ([a, s, b], [0.0, s, 0.0]),
            _ => ([a, b, s], [0.0, 0.0, s]),
        };
        pts.push(p.map(|c| c as f32));
        nrm.push(n.map(|c| c as f32));
    }
    let cams = cameras(30, 5.0);
    let vis = visibility(&pts, &nrm, &cams);
    let (mut mesh, stats) = cut(&pts, &vis, &cams);
    assert!(is_watertight(&mesh), "{stats:?}");
    // Every vertex is a sample, so on the box surface; no camera or stray vertex got in.
    for p in &mesh.positions {
        let m = p.iter().map(|c| c.abs()).fold(0.0f32, f32::max);
        assert!((m - 1.0).abs() < 1e-4, "{p:?}");
    }
    // Most samples are used: the surface follows the box, it does not shortcut it.
    assert!(
        mesh.positions.len() as f64 > 0.9 * pts.len() as f64,
        "{} vertices",
        mesh.positions.len()
    );
    clean_supported(&mut mesh, &pts, &stats);
    assert!(is_watertight(&mesh));
    assert_eq!(manifold_problems(&mesh), Vec::<String>::new());
}

#[test]
fn a_noisy_half_observed_surface_cleans_to_a_manifold() {
    // Heavy noise and cameras on one side only: removing long-edge faces leaves bow ties
    // (seed 5: one); the cleaned mesh must be an oriented manifold with boundary.
    let mut rng = Rng::new(5);
    let (pts, nrm) = sphere_samples(4000, &mut rng, 0.03);
    let cams: Vec<[f64; 3]> = cameras(40, 3.0)
        .into_iter()
        .filter(|c| c[2] > 0.5)
        .collect();
    let vis = visibility(&pts, &nrm, &cams);
    let (mut mesh, cut_stats) = cut(&pts, &vis, &cams);
    let stats = clean_supported(&mut mesh, &pts, &cut_stats);
    assert!(mesh.triangles.len() > 1000, "{stats:?}");
    assert_eq!(manifold_problems(&mesh), Vec::<String>::new(), "{stats:?}");
}

#[test]
fn cleaning_is_deterministic() {
    // Many overlapping fins and bow ties (faces added between random vertices of a cut
    // sphere): the repairs' choices once followed hash-map order, which std seeds per map, so
    // the same input cleaned twice gave different meshes.
    let mut rng = Rng::new(11);
    let (pts, nrm) = sphere_samples(3000, &mut rng, 0.01);
    let cams = cameras(30, 3.0);
    let vis = visibility(&pts, &nrm, &cams);
    let (mut mesh, _) = cut(&pts, &vis, &cams);
    let n = mesh.triangles.len();
    for _ in 0..n / 10 {
        let t = mesh.triangles[(rng.f64() * n as f64) as usize % n];
        let other = (rng.f64() * mesh.positions.len() as f64) as u32 % mesh.positions.len() as u32;
        mesh.triangles.push([t[1], t[0], other]);
        mesh.triangles.push([t[0], t[1], other]);
    }
    let opts = CleanOptions::default();
    let mut a = mesh.clone();
    let mut b = mesh;
    clean(&mut a, &opts, None);
    clean(&mut b, &opts, None);
    assert!(a == b, "the same mesh cleaned twice differs");
    assert_eq!(manifold_problems(&a), Vec::<String>::new());
}

#[test]
fn bow_ties_fins_and_flipped_pairs_are_repaired() {
    let p = |x: f32, y: f32, z: f32| [x, y, z];
    let mut mesh = Mesh {
        positions: vec![
            p(0.0, 0.0, 0.0),
            p(1.0, 0.0, 0.0),
            p(0.0, 1.0, 0.0),
            p(-1.0, 0.0, 0.0),
            p(0.0, -1.0, 0.0),
            p(5.0, 0.0, 0.0),
            p(6.0, 0.0, 0.0),
            p(5.5, 1.0, 0.0),
            p(5.5, -1.0, 0.0),
            p(5.5, 0.0, 1.0),
            p(5.5, 0.2, 0.3),
        ],
        triangles: vec![
            // A bow tie at vertex 0: two fans that share only that vertex.
            [0, 1, 2],
            [0, 3, 4],
            // A fin: four faces on edge 5-6, two running each way (the last one small).
            [5, 6, 7],
            [6, 5, 8],
            [5, 6, 9],
            [6, 5, 10],
        ],
        ..Default::default()
    };
    mesh.colors = vec![[0; 3]; mesh.positions.len()];
    let before = manifold_problems(&mesh);
    assert!(before.iter().any(|p| p.contains("faces")), "{before:?}");
    assert!(before.iter().any(|p| p.contains("fans")), "{before:?}");
    let stats = clean(
        &mut mesh,
        &CleanOptions {
            support_factor: 0.0,
            long_edge_factor: 1e6,
            min_component_fraction: 0.0,
            max_hole_edges: 0,
            smoothing_iterations: 0,
        },
        None,
    );
    assert_eq!(manifold_problems(&mesh), Vec::<String>::new(), "{stats:?}");
    assert!(stats.non_manifold_vertices_split >= 1, "{stats:?}");
    // On the fin edge the largest face and an oppositely running partner are kept.
    assert_eq!(mesh.triangles.len(), 4, "{:?}", mesh.triangles);
    assert_eq!(mesh.positions.len(), 10, "the bow tie's vertex is now two");

    // Splitting alone: the two fans of a bow tie get separate vertices.
    let mut tie = Mesh {
        positions: vec![
            p(0.0, 0.0, 0.0),
            p(1.0, 0.0, 0.0),
            p(0.0, 1.0, 0.0),
            p(-1.0, 0.0, 0.0),
            p(0.0, -1.0, 0.0),
        ],
        triangles: vec![[0, 1, 2], [0, 3, 4]],
        ..Default::default()
    };
    assert_eq!(split_non_manifold_vertices(&mut tie), 1);
    assert_eq!(tie.positions.len(), 6);
    assert_ne!(tie.triangles[0][0], tie.triangles[1][0]);
}

#[test]
fn bad_inputs_are_clear_errors() {
    let pts = vec![
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
    ];
    let cams = vec![[5.0, 5.0, 5.0]];
    let colors = vec![[0; 3]; 5];
    let none = vec![Vec::new(); 5];
    assert_eq!(
        graph_cut(&pts, &colors, &none, &cams, &GraphCutOptions::default()).err(),
        Some(GraphCutError::NoVisibility)
    );
    let bad = vec![vec![0], vec![3], vec![0], vec![0], vec![0]];
    assert!(matches!(
        graph_cut(&pts, &colors, &bad, &cams, &GraphCutOptions::default()),
        Err(GraphCutError::UnknownView {
            point: 1,
            view: 3,
            ..
        })
    ));
    let nan = vec![
        [f32::NAN, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    assert!(
        graph_cut(
            &nan,
            &colors[..4],
            &vec![vec![0]; 4],
            &cams,
            &GraphCutOptions::default()
        )
        .is_err()
    );
    let few = vec![[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0]];
    assert!(
        graph_cut(
            &few,
            &colors[..2],
            &vec![vec![0]; 2],
            &cams,
            &GraphCutOptions::default()
        )
        .is_err()
    );
    let flat: Vec<[f32; 3]> = (0..20)
        .map(|i| [i as f32, (i * i % 7) as f32, 0.0])
        .collect();
    // All samples coplanar, but the camera lifts the set into 3D: still meshable, no panic.
    let r = graph_cut(
        &flat,
        &[[0; 3]; 20],
        &vec![vec![0]; 20],
        &[[5.0, 5.0, 5.0]],
        &GraphCutOptions::default(),
    );
    assert!(r.is_ok());
}

#[test]
fn faces_no_sample_supports_are_removed() {
    // Samples on the unit square z = 0 and on a roof patch at z = 1 over x > 2: faces on the
    // sampled ground stay, a bridge from the ground up to the roof goes.
    let mut samples = Vec::new();
    for i in 0..=20 {
        for j in 0..=20 {
            samples.push([i as f32 / 20.0, j as f32 / 20.0, 0.0]);
            samples.push([2.0 + i as f32 / 20.0, j as f32 / 20.0, 1.0]);
        }
    }
    let mut mesh = Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.0],
            [2.0, 0.0, 1.0],
            [2.0, 1.0, 1.0],
        ],
        triangles: vec![[0, 1, 2], [1, 3, 2], [1, 4, 5], [1, 5, 3]],
        ..Default::default()
    };
    assert_eq!(remove_unsupported(&mut mesh, &samples, 0.1), 2);
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [1, 3, 2]]);
    // Off, or with no samples: nothing is removed.
    assert_eq!(remove_unsupported(&mut mesh, &[], 0.1), 0);
    assert_eq!(remove_unsupported(&mut mesh, &samples, 0.0), 0);
}

#[test]
fn a_noisy_ground_with_outliers_under_it_is_meshed_at_its_samples() {
    // A noisy ground seen from above, a few samples well under it (as MVS leaves them): the
    // cells σ behind the ground samples lie under the regular ones, and with the inside weight
    // only there the cut ran along big facets through the lowest samples.
    let mut rng = Rng::new(11);
    let noise = 0.004;
    let mut pts = Vec::new();
    for i in 0..=40 {
        for j in 0..=40 {
            let outlier = rng.f64() < 0.02;
            let z = if outlier {
                -0.05 - 0.05 * rng.f64()
            } else {
                noise * (2.0 * rng.f64() - 1.0)
            };
            pts.push([i as f32 / 20.0 - 1.0, j as f32 / 20.0 - 1.0, z as f32]);
        }
    }
    let cams: Vec<[f64; 3]> = cameras(40, 3.0)
        .into_iter()
        .filter(|c| c[2] > 0.5)
        .collect();
    let vis = visibility(&pts, &vec![[0.0, 0.0, 1.0]; pts.len()], &cams);
    let opts = GraphCutOptions {
        // σ (0.28) deeper than the outliers (0.05–0.1), as the median Delaunay edge is
        // outdoors and on bunny's ground; with the inside weight at σ only, the faces sat
        // 0.068 from the ground on average.
        sigma_factor: 4.0,
        ..GraphCutOptions::default()
    };
    let (mesh, stats) = graph_cut(&pts, &vec![[0; 3]; pts.len()], &vis, &cams, &opts).unwrap();
    // Area and mean |height| of the faces over the central part of the ground.
    let (mut area, mut height) = (0.0f64, 0.0f64);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize].map(f64::from));
        let centre = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
        if centre[0].abs() > 0.7 || centre[1].abs() > 0.7 {
            continue;
        }
        let s = 0.5 * comvs_core::geometry::norm(mesh.triangle_cross(t));
        area += s;
        height += s * centre[2].abs();
    }
    let height = height / area;
    assert_eq!(stats.rays_abandoned, 0, "{stats:?}");
    assert!(
        (area - 1.96).abs() < 0.1,
        "the centre of the ground is covered once: area {area} of 1.96"
    );
    assert!(
        height < noise,
        "mean |height| {height} of the faces: the regular samples are within {noise}"
    );
}
