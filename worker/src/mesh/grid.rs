//! A uniform grid over a fixed point set for "is any point within r of q" queries.

use super::FixedMap;
pub struct PointGrid<'a> {
    points: &'a [[f32; 3]],
    cell: f32,
    /// Point indices grouped by cell.
    order: Vec<u32>,
    /// Cell → range in `order`.
    ranges: FixedMap<[i32; 3], (u32, u32)>,
}

impl<'a> PointGrid<'a> {
    /// A grid with cells of side `r` (> 0): a point within `r` of a query lies in the query's
    /// cell or one of its 26 neighbours. Non-finite points are left out.
    pub fn new(points: &'a [[f32; 3]], r: f32) -> Self {
        assert!(r > 0.0 && r.is_finite(), "grid cell {r}");
        let key = |p: &[f32; 3]| p.map(|c| (c / r).floor() as i32);
        let mut keyed: Vec<([i32; 3], u32)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
            .map(|(i, p)| (key(p), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut ranges = FixedMap::default();
        let mut s = 0;
        while s < keyed.len() {
            let mut e = s + 1;
            while e < keyed.len() && keyed[e].0 == keyed[s].0 {
                e += 1;
            }
            ranges.insert(keyed[s].0, (s as u32, e as u32));
            s = e;
        }
        PointGrid {
            points,
            cell: r,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
            ranges,
        }
    }

    /// The distance from point `i` of the set to its nearest other point, if that is within
    /// the grid's `r`.
    pub fn nearest_other(&self, i: usize) -> Option<f32> {
        let q = self.points[i];
        let best = self
            .candidates(q)
            .filter(|&j| j as usize != i)
            .map(|j| dist2(self.points[j as usize], q))
            .fold(f32::INFINITY, f32::min);
        let d = best.sqrt();
        (d <= self.cell).then_some(d)
    }

    /// Is some point within the grid's `r` of `q`?
    pub fn any_within(&self, q: [f32; 3]) -> bool {
        let r2 = self.cell * self.cell;
        self.candidates(q)
            .any(|j| dist2(self.points[j as usize], q) <= r2)
    }

    /// Indices of the points in `q`'s cell and its 26 neighbours (its own cell first: for a
    /// supported query the answer is usually there).
    fn candidates(&self, q: [f32; 3]) -> impl Iterator<Item = u32> + '_ {
        let c = q.map(|x| (x / self.cell).floor() as i32);
        NEIGHBOURS.iter().flat_map(move |d| {
            let k = [c[0] + d[0], c[1] + d[1], c[2] + d[2]];
            let (s, e) = self.ranges.get(&k).copied().unwrap_or((0, 0));
            self.order[s as usize..e as usize].iter().copied()
        })
    }
}

fn dist2(p: [f32; 3], q: [f32; 3]) -> f32 {
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
}

/// The 27 cell offsets, the centre first.
const NEIGHBOURS: [[i32; 3]; 27] = {
    let mut t = [[0; 3]; 27];
    let mut n = 1;
    let mut i = 0;
    while i < 27 {
        let d = [i / 9 - 1, (i / 3) % 3 - 1, i % 3 - 1];
        if !(d[0] == 0 && d[1] == 0 && d[2] == 0) {
            t[n] = d;
            n += 1;
        }
        i += 1;
    }
    t
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_within_matches_brute_force() {
        let mut rng = comvs_core::testing::Rng::new(9);
        let pts: Vec<[f32; 3]> = (0..500)
            .map(|_| [rng.f64() as f32, rng.f64() as f32, rng.f64() as f32 * 0.1])
            .collect();
        for r in [0.01f32, 0.05, 0.3] {
            let grid = PointGrid::new(&pts, r);
            for _ in 0..2000 {
                let q = [
                    rng.f64() as f32 * 1.4 - 0.2,
                    rng.f64() as f32 * 1.4 - 0.2,
                    rng.f64() as f32 * 0.5 - 0.2,
                ];
                let brute = pts.iter().any(|p| {
                    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2) <= r * r
                });
                assert_eq!(grid.any_within(q), brute, "r {r} q {q:?}");
            }
            for i in (0..pts.len()).step_by(7) {
                let brute = pts
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, p)| {
                        let q = pts[i];
                        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                            .sqrt()
                    })
                    .fold(f32::INFINITY, f32::min);
                let expected = (brute <= r).then_some(brute);
                assert_eq!(grid.nearest_other(i), expected, "r {r} point {i}");
            }
        }
    }
}
