//! Depth-map post-processing (the paper's flag 7): cost and range filter, multi-view
//! consistency, speckle removal and small-gap filling. CPU: it is cheap next to PatchMatch.

use comvs_core::data::DepthMap;
use comvs_core::geometry::{self, Vec3};
use comvs_core::options::FilterOptions;
use comvs_core::scene::ViewGeometry;

/// What filtering kept, for metrics.
#[derive(Debug, Clone, Copy, Default, serde::Serialize, serde::Deserialize)]
pub struct FilterStats {
    pub pixels: usize,
    pub after_cost: usize,
    pub after_consistency: usize,
    pub after_speckles: usize,
    pub filled: usize,
    pub kept: usize,
}

/// World point and world normal of pixel `i` of a depth map.
pub fn world_point(g: &ViewGeometry, m: &DepthMap, i: usize) -> (Vec3, Vec3) {
    let [x, y] = pixel_centre(m, i);
    let d = m.depth[i] as f64;
    let cam = geometry::scale(g.intrinsics.unproject(x, y), d);
    let rt = geometry::transpose(&g.pose.rotation);
    let world = geometry::add(geometry::mat_vec(&rt, cam), g.pose.centre());
    let n = m.normal[i].map(|c| c as f64);
    (world, geometry::mat_vec(&rt, n))
}

/// Continuous coordinates of the centre of pixel `i`.
pub fn pixel_centre(m: &DepthMap, i: usize) -> [f64; 2] {
    [
        (i as u32 % m.width) as f64 + 0.5,
        (i as u32 / m.width) as f64 + 0.5,
    ]
}

/// When two views' depths agree (filtering and fusion use the same test, with their own
/// thresholds).
#[derive(Debug, Clone, Copy)]
pub struct Consistency {
    pub max_px: f64,
    pub max_relative_depth: f64,
    pub min_normal_cos: f64,
}

impl Consistency {
    pub fn new(max_px: f32, max_relative_depth: f32, max_normal_deg: f32) -> Self {
        Self {
            max_px: max_px as f64,
            max_relative_depth: max_relative_depth as f64,
            min_normal_cos: (max_normal_deg as f64).to_radians().cos(),
        }
    }
}

/// How a world point with a world normal, observed by view `r` at pixel `px_r`, agrees with
/// view `s`'s depth map: `Some(index in s)` when the depth there, the forward–backward
/// reprojection error and the normal angle are all within `c`.
pub fn agrees(
    world: Vec3,
    normal: Vec3,
    r: &ViewGeometry,
    px_r: [f64; 2],
    s: &ViewGeometry,
    ms: &DepthMap,
    c: &Consistency,
) -> Option<usize> {
    let (max_px, max_rel, min_cos) = (c.max_px, c.max_relative_depth, c.min_normal_cos);
    let (px, z) = s.project(world)?;
    if !s.contains(px) {
        return None;
    }
    let j = px[1] as usize * ms.width as usize + px[0] as usize;
    let ds = ms.depth[j] as f64;
    if ds <= 0.0 || ((z - ds) / ds).abs() > max_rel {
        return None;
    }
    let (ws, ns) = world_point(s, ms, j);
    let (back, _) = r.project(ws)?;
    if ((back[0] - px_r[0]).powi(2) + (back[1] - px_r[1]).powi(2)).sqrt() > max_px {
        return None;
    }
    (geometry::dot(normal, ns) >= min_cos).then_some(j)
}

/// Filters every map in place. `sources[i]` are the views checked for consistency with view i;
/// `masks[i]` (255 = keep) restricts a view to its region of interest.
pub fn filter_maps(
    maps: &mut [Option<DepthMap>],
    views: &[ViewGeometry],
    sources: &[Vec<usize>],
    masks: &[Option<Vec<u8>>],
    depth_ranges: &[(f32, f32)],
    opts: &FilterOptions,
) -> Vec<FilterStats> {
    let mut stats = vec![FilterStats::default(); maps.len()];
    for (i, m) in maps.iter_mut().enumerate() {
        let Some(m) = m else { continue };
        stats[i].pixels = m.len();
        let (lo, hi) = depth_ranges[i];
        for p in 0..m.len() {
            let masked_out = masks[i].as_ref().is_some_and(|mask| mask[p] < 128);
            if masked_out || m.cost[p] > opts.max_cost || !(m.depth[p] >= lo && m.depth[p] <= hi) {
                m.invalidate(p);
            }
        }
        stats[i].after_cost = m.valid_count();
    }

    // Consistency is judged against the cost-filtered maps of the other views (a snapshot, so
    // the result does not depend on the order views are processed in).
    let snapshot: Vec<Option<DepthMap>> = maps.to_vec();
    let consistency = Consistency::new(
        opts.max_reprojection_px,
        opts.max_relative_depth,
        opts.max_normal_deg,
    );
    for (i, m) in maps.iter_mut().enumerate() {
        let Some(m) = m else { continue };
        let g = &views[i];
        for p in 0..m.len() {
            if !m.is_valid(p) {
                continue;
            }
            let (w, n) = world_point(g, m, p);
            let px = pixel_centre(m, p);
            let agreeing = sources[i]
                .iter()
                .filter(|&&s| {
                    snapshot[s].as_ref().is_some_and(|ms| {
                        agrees(w, n, g, px, &views[s], ms, &consistency).is_some()
                    })
                })
                .count();
            if (agreeing as u32) < opts.min_consistent_views {
                m.invalidate(p);
            }
        }
        stats[i].after_consistency = m.valid_count();
        let min_region = ((opts.speckle_fraction * m.len() as f32).ceil() as usize).max(1);
        remove_speckles(m, 2.0 * opts.max_relative_depth, min_region);
        stats[i].after_speckles = m.valid_count();
        stats[i].filled = fill_gaps(m, opts.fill_min_neighbours, 2.0 * opts.max_relative_depth);
        stats[i].kept = m.valid_count();
    }
    stats
}

/// Removes 4-connected regions (neighbours within `max_rel` relative depth) smaller than
/// `min_region` pixels.
pub fn remove_speckles(m: &mut DepthMap, max_rel: f32, min_region: usize) {
    let (w, h) = (m.width as usize, m.height as usize);
    let mut label = vec![u32::MAX; m.len()];
    let mut stack = Vec::new();
    let mut region = Vec::new();
    for start in 0..m.len() {
        if !m.is_valid(start) || label[start] != u32::MAX {
            continue;
        }
        region.clear();
        stack.push(start);
        label[start] = start as u32;
        while let Some(p) = stack.pop() {
            region.push(p);
            let (x, y) = (p % w, p / w);
            let d = m.depth[p];
            let mut visit = |q: usize| {
                if label[q] == u32::MAX && m.depth[q] > 0.0 && (m.depth[q] - d).abs() <= max_rel * d
                {
                    label[q] = start as u32;
                    stack.push(q);
                }
            };
            if x > 0 {
                visit(p - 1);
            }
            if x + 1 < w {
                visit(p + 1);
            }
            if y > 0 {
                visit(p - w);
            }
            if y + 1 < h {
                visit(p + w);
            }
        }
        if region.len() < min_region {
            for &p in &region {
                m.invalidate(p);
            }
        }
    }
}

/// Fills invalid pixels with at least `min_neighbours` valid 8-neighbours that agree (depth
/// spread within `max_rel`): median depth, mean normal, mean cost. One pass, so only small gaps
/// close. Returns the number of pixels filled.
pub fn fill_gaps(m: &mut DepthMap, min_neighbours: u32, max_rel: f32) -> usize {
    let (w, h) = (m.width as i64, m.height as i64);
    let mut fills = Vec::new();
    for p in 0..m.len() {
        if m.is_valid(p) {
            continue;
        }
        let (x, y) = (p as i64 % w, p as i64 / w);
        let mut ds = Vec::with_capacity(8);
        let mut n = [0.0f32; 3];
        let mut cost = 0.0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                let (qx, qy) = (x + dx, y + dy);
                if (dx, dy) == (0, 0) || qx < 0 || qy < 0 || qx >= w || qy >= h {
                    continue;
                }
                let q = (qy * w + qx) as usize;
                if m.is_valid(q) {
                    ds.push(m.depth[q]);
                    (0..3).for_each(|c| n[c] += m.normal[q][c]);
                    cost += m.cost[q];
                }
            }
        }
        if (ds.len() as u32) < min_neighbours {
            continue;
        }
        ds.sort_by(f32::total_cmp);
        let (lo, hi, med) = (ds[0], ds[ds.len() - 1], ds[ds.len() / 2]);
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if hi - lo > max_rel * med || len <= 0.0 {
            continue;
        }
        fills.push((p, med, n.map(|c| c / len), cost / ds.len() as f32));
    }
    for &(p, d, n, c) in &fills {
        m.depth[p] = d;
        m.normal[p] = n;
        m.cost[p] = c;
    }
    fills.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speckles_are_removed_and_gaps_filled() {
        let mut m = DepthMap::empty(20, 10);
        for p in 0..m.len() {
            m.depth[p] = 2.0;
            m.normal[p] = [0.0, 0.0, -1.0];
            m.cost[p] = 0.2;
        }
        // A 2-pixel speckle at a different depth, and a one-pixel hole.
        m.depth[25] = 3.0;
        m.depth[26] = 3.0;
        m.invalidate(150);
        remove_speckles(&mut m, 0.02, 5);
        assert!(!m.is_valid(25) && !m.is_valid(26));
        assert!(m.is_valid(24) && m.is_valid(27));
        let filled = fill_gaps(&mut m, 6, 0.02);
        assert_eq!(filled, 3);
        assert!(m.is_valid(150) && (m.depth[150] - 2.0).abs() < 1e-6);
    }
}
