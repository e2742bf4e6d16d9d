//! Delaunay tetrahedralization against brute force on random and degenerate inputs.

use comvs_core::testing::Rng;
use comvs_worker::mesh::delaunay::{Delaunay, DelaunayError, INFINITE};

fn c3(p: &[f64; 3]) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Brute force: every finite tetrahedron is positive and no input point is strictly inside its
/// circumsphere; every point is a vertex; random points inside the hull lie in some finite
/// tetrahedron and points outside in none.
fn brute_force_check(name: &str, input: &[[f64; 3]], dt: &Delaunay) {
    dt.check(true).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut used = vec![false; dt.vertex_count()];
    let finite: Vec<[u32; 4]> = dt
        .live()
        .map(|t| dt.tet(t as usize))
        .filter(|v| !v.contains(&INFINITE))
        .collect();
    for v in &finite {
        let p = v.map(|i| dt.points[i as usize]);
        assert!(
            robust::orient3d(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3])) > 0.0,
            "{name}: flat or inverted tet"
        );
        for &i in v {
            used[i as usize] = true;
        }
        for (k, q) in dt.points.iter().enumerate() {
            if v.contains(&(k as u32)) {
                continue;
            }
            let s = robust::insphere(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]), c3(q));
            assert!(
                s <= 0.0,
                "{name}: point {k} strictly inside the circumsphere of {v:?}"
            );
        }
    }
    assert!(used.iter().all(|&u| u), "{name}: a point is not a vertex");
    for (i, p) in input.iter().enumerate() {
        assert_eq!(dt.points[dt.vertex_of_input[i] as usize], *p);
    }
    // Coverage of the convex hull, sampled.
    let hull: Vec<[u32; 3]> = dt
        .live()
        .map(|t| dt.tet(t as usize))
        .filter(|v| v.contains(&INFINITE))
        .map(|v| {
            let k = v.iter().position(|&x| x == INFINITE).unwrap();
            let mut f = [0u32; 3];
            let mut m = 0;
            for (j, &x) in v.iter().enumerate() {
                if j != k {
                    f[m] = x;
                    m += 1;
                }
            }
            f
        })
        .collect();
    assert!(!hull.is_empty());
    let mut rng = Rng::new(77);
    let (lo, hi) = bounds(&dt.points);
    for _ in 0..300 {
        let q = [0, 1, 2].map(|k| lo[k] + (hi[k] - lo[k]) * (rng.f64() * 1.2 - 0.1));
        let inside_tets = finite
            .iter()
            .filter(|v| {
                let p = v.map(|i| dt.points[i as usize]);
                (0..4).all(|i| {
                    let mut w = p;
                    w[i] = q;
                    robust::orient3d(c3(&w[0]), c3(&w[1]), c3(&w[2]), c3(&w[3])) >= 0.0
                })
            })
            .count();
        let beyond_hull = dt.live().filter(|&t| dt.is_infinite(t)).any(|t| {
            let v = dt.tet(t as usize);
            let k = v.iter().position(|&x| x == INFINITE).unwrap();
            let w: Vec<[f64; 3]> = (0..4)
                .map(|j| if j == k { q } else { dt.points[v[j] as usize] })
                .collect();
            robust::orient3d(c3(&w[0]), c3(&w[1]), c3(&w[2]), c3(&w[3])) > 0.0
        });
        assert_eq!(
            inside_tets > 0,
            !beyond_hull,
            "{name}: sample {q:?} hull membership"
        );
    }
}

fn bounds(p: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in p {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    (lo, hi)
}

#[test]
fn random_points() {
    let mut rng = Rng::new(1);
    for n in [4, 5, 10, 50, 200] {
        let pts: Vec<[f64; 3]> = (0..n).map(|_| [rng.f64(), rng.f64(), rng.f64()]).collect();
        let dt = Delaunay::build(&pts).unwrap();
        brute_force_check(&format!("random {n}"), &pts, &dt);
    }
}

#[test]
fn grid_points() {
    let mut pts = Vec::new();
    for x in 0..5 {
        for y in 0..4 {
            for z in 0..3 {
                pts.push([x as f64, y as f64, z as f64]);
            }
        }
    }
    let dt = Delaunay::build(&pts).unwrap();
    brute_force_check("grid", &pts, &dt);
    // The grid's volume is 4·3·2 = 24: the finite tets fill it exactly.
    let vol: f64 = dt
        .live()
        .filter(|&t| !dt.is_infinite(t))
        .map(|t| {
            let v = dt.tet(t as usize).map(|i| dt.points[i as usize]);
            robust::orient3d(c3(&v[0]), c3(&v[1]), c3(&v[2]), c3(&v[3])) / 6.0
        })
        .sum();
    assert!((vol - 24.0).abs() < 1e-9, "volume {vol}");
}

#[test]
fn co_spherical_points() {
    // Points on a sphere with exact coordinates (Pythagorean triples): all co-spherical.
    let mut pts = Vec::new();
    for &(a, b, c) in &[
        (0, 0, 5),
        (0, 3, 4),
        (0, 4, 3),
        (3, 0, 4),
        (4, 0, 3),
        (0, 5, 0),
        (5, 0, 0),
        (3, 4, 0),
        (4, 3, 0),
    ] {
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    let p = [sx * a as f64, sy * b as f64, sz * c as f64];
                    if !pts.contains(&p) {
                        pts.push(p);
                    }
                }
            }
        }
    }
    let dt = Delaunay::build(&pts).unwrap();
    brute_force_check("co-spherical", &pts, &dt);
}

#[test]
fn partly_co_planar_points_and_duplicates() {
    let mut rng = Rng::new(4);
    // A planar patch, one point above it, and duplicates of some points.
    let mut pts: Vec<[f64; 3]> = (0..60).map(|_| [rng.f64(), rng.f64(), 0.0]).collect();
    pts.push([0.5, 0.5, 1.0]);
    pts.push(pts[3]);
    pts.push(pts[10]);
    pts.push(pts[60]);
    let dt = Delaunay::build(&pts).unwrap();
    assert_eq!(dt.vertex_count(), 61);
    assert_eq!(dt.vertex_of_input[61], dt.vertex_of_input[3]);
    assert_eq!(dt.vertex_of_input[62], dt.vertex_of_input[10]);
    assert_eq!(dt.vertex_of_input[63], dt.vertex_of_input[60]);
    brute_force_check("coplanar patch", &pts, &dt);
}

#[test]
fn degenerate_inputs_are_clear_errors() {
    let flat: Vec<[f64; 3]> = (0..20)
        .map(|i| [i as f64, (i * i % 7) as f64, 0.0])
        .collect();
    assert_eq!(
        Delaunay::build(&flat).err(),
        Some(DelaunayError::Coplanar(20))
    );
    let line: Vec<[f64; 3]> = (0..10).map(|i| [i as f64; 3]).collect();
    assert_eq!(
        Delaunay::build(&line).err(),
        Some(DelaunayError::Coplanar(10))
    );
    assert_eq!(
        Delaunay::build(&[[0.0; 3]; 3]).err(),
        Some(DelaunayError::TooFewPoints(1))
    );
    assert!(matches!(
        Delaunay::build(&[[0.0, 0.0, f64::NAN], [1.0; 3], [2.0; 3], [3.0; 3]]),
        Err(DelaunayError::NonFinite { index: 0, .. })
    ));
}

#[test]
fn larger_random_cloud_is_locally_delaunay() {
    let mut rng = Rng::new(8);
    let pts: Vec<[f64; 3]> = (0..20_000)
        .map(|_| [rng.f64(), rng.f64(), rng.f64() * 0.2])
        .collect();
    let dt = Delaunay::build(&pts).unwrap();
    dt.check(true).unwrap();
    // About 6.5 tetrahedra per point for uniform random points.
    let ratio = dt.finite_count() as f64 / pts.len() as f64;
    assert!((5.5..7.5).contains(&ratio), "{ratio}");
}
