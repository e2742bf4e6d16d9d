//! The k nearest neighbours of every point of a set, over a uniform grid: the in-plane scale
//! of each initial Gaussian comes from its neighbours' distances.

use std::collections::HashMap;

/// For every point, the squared distances to its `k` nearest other points, ascending (fewer
/// when the set has fewer than k + 1 points). Points must be finite.
pub fn knn_squared_distances(points: &[[f32; 3]], k: usize) -> Vec<Vec<f32>> {
    let n = points.len();
    if n == 0 || k == 0 {
        return vec![Vec::new(); n];
    }
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    // About one point per cell for a volume; a flat set (a plane, a line) still gets a cell
    // from its largest extent.
    let ext: [f32; 3] = std::array::from_fn(|a| (hi[a] - lo[a]).max(0.0));
    let volume = ext.iter().map(|&e| e.max(1e-12) as f64).product::<f64>();
    let largest = ext.iter().cloned().fold(0.0f32, f32::max) as f64;
    let cell = (volume / n as f64)
        .cbrt()
        .max(largest / (n as f64).sqrt())
        .max(1e-9) as f32;
    let key = |p: &[f32; 3]| -> [i32; 3] {
        std::array::from_fn(|a| ((p[a] - lo[a]) / cell).floor() as i32)
    };
    let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        cells.entry(key(p)).or_default().push(i as u32);
    }
    let max_ring = ext
        .iter()
        .map(|&e| (e / cell).ceil() as i32 + 1)
        .max()
        .unwrap_or(1);
    let want = k.min(n - 1);
    if want == 0 {
        return vec![Vec::new(); n];
    }
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let c = key(p);
            let mut best: Vec<f32> = Vec::with_capacity(want + 1);
            for ring in 0..=max_ring {
                for dx in -ring..=ring {
                    for dy in -ring..=ring {
                        for dz in -ring..=ring {
                            if dx.abs().max(dy.abs()).max(dz.abs()) != ring {
                                continue;
                            }
                            let Some(list) = cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                                continue;
                            };
                            for &j in list {
                                if j as usize == i {
                                    continue;
                                }
                                let q = points[j as usize];
                                let d2 = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f32>();
                                if best.len() < want || d2 < best[want - 1] {
                                    let at = best.partition_point(|&b| b <= d2);
                                    best.insert(at, d2);
                                    best.truncate(want);
                                }
                            }
                        }
                    }
                }
                // Points in rings beyond this one are at least `ring · cell` away.
                let reach = ring as f32 * cell;
                if best.len() == want && best[want - 1] <= reach * reach {
                    break;
                }
            }
            best
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use comvs_core::random::Rng;

    fn brute(points: &[[f32; 3]], k: usize) -> Vec<Vec<f32>> {
        points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut d: Vec<f32> = points
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, q)| (0..3).map(|a| (q[a] - p[a]).powi(2)).sum())
                    .collect();
                d.sort_by(f32::total_cmp);
                d.truncate(k);
                d
            })
            .collect()
    }

    #[test]
    fn matches_brute_force_on_clouds_planes_lines_and_duplicates() {
        let mut rng = Rng::new(9);
        let mut cases: Vec<Vec<[f32; 3]>> = Vec::new();
        cases.push(
            (0..500)
                .map(|_| [rng.f64(), rng.f64(), rng.f64()].map(|v| v as f32))
                .collect(),
        );
        cases.push(
            (0..300)
                .map(|_| [rng.f64() as f32 * 10.0, rng.f64() as f32, 0.0])
                .collect(),
        );
        cases.push((0..100).map(|_| [rng.f64() as f32, 0.0, 0.0]).collect());
        // Clusters far apart and exact duplicates.
        let mut c: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let o = if i % 2 == 0 { 0.0 } else { 1000.0 };
                [o + rng.f64() as f32, rng.f64() as f32, rng.f64() as f32]
            })
            .collect();
        c.push(c[0]);
        c.push(c[0]);
        cases.push(c);
        cases.push(vec![[1.0, 2.0, 3.0]]);
        cases.push(vec![[0.0; 3], [1.0, 0.0, 0.0]]);
        for (n, pts) in cases.iter().enumerate() {
            for k in [1, 3, 8] {
                assert_eq!(
                    knn_squared_distances(pts, k),
                    brute(pts, k),
                    "case {n}, k = {k}"
                );
            }
        }
    }
}
