//! Thinning of fused samples before tetrahedralization: a point merges into an already kept
//! point when, in every view that sees it, the two reproject within `max_px` pixels and
//! `max_relative_depth` of each other (ARCHITECTURE.md, "Meshing"). Visibility lists are merged, so no
//! evidence is lost; the kept point's position stays.

use super::FixedMap;
use comvs_core::scene::ViewGeometry;

pub struct Thinned {
    pub positions: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    pub visibility: Vec<Vec<u32>>,
}

pub fn thin(
    positions: &[[f32; 3]],
    colors: &[[u8; 3]],
    visibility: &[Vec<u32>],
    views: &[ViewGeometry],
    max_px: f64,
    max_relative_depth: f64,
) -> Thinned {
    let p64 = |p: &[f32; 3]| p.map(|c| c as f64);
    // Merge radius per point: max_px at its depth in its closest view.
    let radius: Vec<f64> = positions
        .iter()
        .zip(visibility)
        .map(|(p, vis)| {
            vis.iter()
                .filter_map(|&v| {
                    let g = &views[v as usize];
                    g.project(p64(p))
                        .map(|(_, z)| max_px * z / g.intrinsics.fx.min(g.intrinsics.fy))
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut finite: Vec<f64> = radius
        .iter()
        .copied()
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    if finite.is_empty() {
        return Thinned {
            positions: positions.to_vec(),
            colors: colors.to_vec(),
            visibility: visibility.to_vec(),
        };
    }
    let mid = finite.len() / 2;
    finite.select_nth_unstable_by(mid, f64::total_cmp);
    let cell = finite[mid] * 2.0;
    let key = |p: &[f64; 3]| [0, 1, 2].map(|k| (p[k] / cell).floor() as i64);
    let mut grid: FixedMap<[i64; 3], Vec<u32>> = FixedMap::default();
    let mut out = Thinned {
        positions: Vec::new(),
        colors: Vec::new(),
        visibility: Vec::new(),
    };
    for (i, p) in positions.iter().enumerate() {
        let pf = p64(p);
        let k = key(&pf);
        let mut merged = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cands) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &q in cands {
                        if agrees_everywhere(
                            &pf,
                            &p64(&out.positions[q as usize]),
                            &visibility[i],
                            views,
                            max_px,
                            max_relative_depth,
                        ) {
                            merged = Some(q);
                            break 'search;
                        }
                    }
                }
            }
        }
        match merged {
            Some(q) => {
                let vis = &mut out.visibility[q as usize];
                for &v in &visibility[i] {
                    if !vis.contains(&v) {
                        vis.push(v);
                    }
                }
                vis.sort_unstable();
            }
            None => {
                let id = out.positions.len() as u32;
                out.positions.push(*p);
                out.colors.push(colors.get(i).copied().unwrap_or([200; 3]));
                out.visibility.push(visibility[i].clone());
                grid.entry(k).or_default().push(id);
            }
        }
    }
    out
}

fn agrees_everywhere(
    p: &[f64; 3],
    q: &[f64; 3],
    vis: &[u32],
    views: &[ViewGeometry],
    max_px: f64,
    max_rel: f64,
) -> bool {
    !vis.is_empty()
        && vis.iter().all(|&v| {
            let g = &views[v as usize];
            match (g.project(*p), g.project(*q)) {
                (Some((a, za)), Some((b, zb))) => {
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() <= max_px
                        && ((za - zb) / za).abs() <= max_rel
                }
                _ => false,
            }
        })
}
