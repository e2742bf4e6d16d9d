//! Fusion of filtered depth maps into a point cloud with visibility (ARCHITECTURE.md, "Filtering and fusion").
//!
//! Each not-yet-fused valid pixel starts a cluster; every view that can see its point (its
//! source views and the views that use it as a source) contributes the pixel there if it
//! agrees (relative depth, forward–backward reprojection, normal angle). Clusters with at least
//! `min_views` members become one point: the mean position, normal and colour, the mean
//! confidence, and the sorted list of member views. Member pixels are then fused and not reused.

use comvs_core::geometry::{self, Vec3};
use comvs_core::scene::ViewGeometry;

use super::filter::{Consistency, agrees, pixel_centre, world_point};
use comvs_core::data::{DepthMap, PointCloud};
use comvs_core::options::FusionOptions;

/// Fuses `maps` (index-aligned with `views`, `rgb` and `neighbours`).
pub fn fuse(
    maps: &[Option<DepthMap>],
    views: &[ViewGeometry],
    rgb: &[&[u8]],
    neighbours: &[Vec<usize>],
    opts: &FusionOptions,
) -> PointCloud {
    // Views to check for each reference: its sources plus those that chose it as a source.
    let mut candidates: Vec<Vec<usize>> = neighbours.to_vec();
    for (i, ns) in neighbours.iter().enumerate() {
        for &j in ns {
            if !candidates[j].contains(&i) {
                candidates[j].push(i);
            }
        }
    }
    let mut fused: Vec<Vec<bool>> = maps
        .iter()
        .map(|m| m.as_ref().map_or(Vec::new(), |m| vec![false; m.len()]))
        .collect();
    let consistency = Consistency::new(
        opts.max_reprojection_px,
        opts.max_relative_depth,
        opts.max_normal_deg,
    );
    let mut cloud = PointCloud::default();
    let mut members: Vec<(usize, usize)> = Vec::new();
    for r in 0..maps.len() {
        let Some(mr) = &maps[r] else { continue };
        for p in 0..mr.len() {
            if !mr.is_valid(p) || fused[r][p] {
                continue;
            }
            fused[r][p] = true;
            let (world, normal) = world_point(&views[r], mr, p);
            let px = pixel_centre(mr, p);
            members.clear();
            members.push((r, p));
            for &s in &candidates[r] {
                let Some(ms) = &maps[s] else { continue };
                if let Some(q) = agrees(world, normal, &views[r], px, &views[s], ms, &consistency)
                    .filter(|&q| !fused[s][q])
                {
                    members.push((s, q));
                }
            }
            if (members.len() as u32) < opts.min_views {
                continue;
            }
            let mut pos = [0.0f64; 3];
            let mut nrm = [0.0f64; 3];
            let mut col = [0.0f64; 3];
            let mut conf = 0.0f64;
            let mut vis = Vec::with_capacity(members.len());
            for &(v, q) in &members {
                fused[v][q] = true;
                let m = maps[v].as_ref().expect("member map");
                let (w, n) = world_point(&views[v], m, q);
                pos = geometry::add(pos, w);
                nrm = geometry::add(nrm, n);
                for c in 0..3 {
                    col[c] += rgb[v][q * 3 + c] as f64;
                }
                conf += (1.0 - m.cost[q] as f64).clamp(0.0, 1.0);
                vis.push(v as u32);
            }
            let k = members.len() as f64;
            let n: Vec3 = geometry::normalize(nrm);
            vis.sort_unstable();
            vis.dedup();
            cloud.positions.push(pos.map(|c| (c / k) as f32));
            cloud.normals.push(n.map(|c| c as f32));
            cloud.colors.push(col.map(|c| (c / k).round() as u8));
            cloud.confidence.push((conf / k) as f32);
            cloud.visibility.push(vis);
        }
    }
    cloud
}
