//! TSDF fusion + marching cubes: the paper's ablation baseline (and Open3D's
//! `ScalableTSDFVolume` counterpart), over the filtered MVS depth maps.
//!
//! - Sparse volume of 8³-voxel blocks, allocated where a view's depth samples ± truncation land.
//! - Each view updates the voxels of the blocks it touched: sdf = depth(pixel) − z(voxel), along
//!   the optical axis, kept when ≥ −truncation, stored as min(1, sdf/trunc), weighted running
//!   mean (weight 1 per observation), colour likewise.
//! - Marching cubes without a lookup table: per cube face, edge crossings are paired so that
//!   positive corners are separated (the same rule from both cubes sharing a face, so the
//!   surface is crack-free); the face segments chain into loops, each fanned into triangles.
//!   This gives the standard marching-cubes triangle counts for unambiguous cubes.

use comvs_core::data::DepthMap;
use comvs_core::geometry;
use comvs_core::options::TsdfOptions;
use comvs_core::scene::ViewGeometry;
use serde::Serialize;

use super::{FixedMap, FixedSet, Mesh};

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct TsdfStats {
    pub voxel_size: f64,
    pub truncation: f64,
    pub blocks: usize,
    pub voxels: usize,
    pub faces: usize,
}

const B: i64 = 8;
const BV: usize = (B * B * B) as usize;

#[derive(Clone)]
struct Block {
    tsdf: Vec<f32>,
    weight: Vec<f32>,
    color: Vec<[f32; 3]>,
}

impl Block {
    fn new() -> Self {
        Self {
            tsdf: vec![1.0; BV],
            weight: vec![0.0; BV],
            color: vec![[0.0; 3]; BV],
        }
    }
}

struct Volume {
    voxel: f64,
    blocks: FixedMap<[i64; 3], Block>,
}

impl Volume {
    fn voxel_index(p: [i64; 3]) -> ([i64; 3], usize) {
        let b = p.map(|c| c.div_euclid(B));
        let l = p.map(|c| c.rem_euclid(B));
        (b, (l[2] * B * B + l[1] * B + l[0]) as usize)
    }

    fn sample(&self, p: [i64; 3], min_weight: f32) -> Option<(f32, [f32; 3])> {
        let (b, i) = Self::voxel_index(p);
        let blk = self.blocks.get(&b)?;
        (blk.weight[i] >= min_weight).then(|| (blk.tsdf[i], blk.color[i]))
    }
}

/// Default voxel: twice the median pixel footprint of the valid depths.
fn default_voxel(maps: &[Option<DepthMap>], views: &[ViewGeometry]) -> f64 {
    let mut footprints = Vec::new();
    for (m, g) in maps.iter().zip(views) {
        let Some(m) = m else { continue };
        for &d in m.depth.iter().step_by(97) {
            if d > 0.0 {
                footprints.push(d as f64 / g.intrinsics.fx);
            }
        }
    }
    if footprints.is_empty() {
        return 0.01;
    }
    let mid = footprints.len() / 2;
    footprints.select_nth_unstable_by(mid, f64::total_cmp);
    2.0 * footprints[mid]
}

pub fn tsdf_mesh(
    maps: &[Option<DepthMap>],
    views: &[ViewGeometry],
    rgb: &[Option<Vec<u8>>],
    opts: &TsdfOptions,
) -> (Mesh, TsdfStats) {
    let voxel = if opts.voxel_size > 0.0 {
        opts.voxel_size
    } else {
        default_voxel(maps, views)
    };
    let trunc = opts.truncation_voxels * voxel;
    let mut vol = Volume {
        voxel,
        blocks: FixedMap::default(),
    };
    for (vi, (m, g)) in maps.iter().zip(views).enumerate() {
        let Some(m) = m else { continue };
        integrate(
            &mut vol,
            m,
            g,
            rgb.get(vi).and_then(|c| c.as_deref()),
            trunc,
        );
    }
    let mut stats = TsdfStats {
        voxel_size: voxel,
        truncation: trunc,
        blocks: vol.blocks.len(),
        voxels: vol.blocks.len() * BV,
        faces: 0,
    };
    let mesh = marching_cubes(&vol, opts.min_weight);
    stats.faces = mesh.triangles.len();
    (mesh, stats)
}

fn integrate(vol: &mut Volume, m: &DepthMap, g: &ViewGeometry, rgb: Option<&[u8]>, trunc: f64) {
    let voxel = vol.voxel;
    let rt = geometry::transpose(&g.pose.rotation);
    let centre = g.pose.centre();
    // Blocks this view touches: along each depth sample's ray within ± truncation.
    let mut touched: FixedSet<[i64; 3]> = FixedSet::default();
    let block_len = voxel * B as f64;
    for y in 0..m.height {
        for x in 0..m.width {
            let d = m.depth[(y * m.width + x) as usize] as f64;
            if d <= 0.0 {
                continue;
            }
            let ray = g.intrinsics.unproject(x as f64 + 0.5, y as f64 + 0.5);
            let steps = ((2.0 * trunc) / (block_len * 0.5)).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let z = d - trunc + 2.0 * trunc * s as f64 / steps as f64;
                let w = geometry::add(geometry::mat_vec(&rt, geometry::scale(ray, z)), centre);
                touched.insert(w.map(|c| (c / block_len).floor() as i64));
            }
        }
    }
    for b in touched {
        let blk = vol.blocks.entry(b).or_insert_with(Block::new);
        for i in 0..BV {
            let l = [(i as i64) % B, (i as i64 / B) % B, i as i64 / (B * B)];
            let w = [0, 1, 2].map(|k| ((b[k] * B + l[k]) as f64 + 0.5) * voxel);
            let Some((px, z)) = g.project(w) else {
                continue;
            };
            if !g.contains(px) {
                continue;
            }
            let j = px[1] as usize * m.width as usize + px[0] as usize;
            let d = m.depth[j] as f64;
            if d <= 0.0 {
                continue;
            }
            let sdf = d - z;
            if sdf < -trunc {
                continue;
            }
            let t = (sdf / trunc).min(1.0) as f32;
            let wt = blk.weight[i];
            blk.tsdf[i] = (blk.tsdf[i] * wt + t) / (wt + 1.0);
            if let Some(rgb) = rgb {
                for c in 0..3 {
                    blk.color[i][c] = (blk.color[i][c] * wt + rgb[j * 3 + c] as f32) / (wt + 1.0);
                }
            }
            blk.weight[i] = wt + 1.0;
        }
    }
}

/// Cube corners as (x, y, z) bits: corner c = x + 2y + 4z.
const CORNER: [[i64; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];
/// The six faces as corner cycles, counter-clockwise seen from outside the cube.
const FACES: [[usize; 4]; 6] = [
    [0, 4, 6, 2],
    [1, 3, 7, 5],
    [0, 1, 5, 4],
    [2, 6, 7, 3],
    [0, 2, 3, 1],
    [4, 5, 7, 6],
];

fn marching_cubes(vol: &Volume, min_weight: f32) -> Mesh {
    let mut mesh = Mesh::default();
    // Vertex per grid edge: (lower corner, axis).
    let mut edge_vertex: FixedMap<([i64; 3], u8), u32> = FixedMap::default();
    let mut keys: Vec<&[i64; 3]> = vol.blocks.keys().collect();
    keys.sort();
    for b in keys {
        for i in 0..BV as i64 {
            let base = [
                b[0] * B + i % B,
                b[1] * B + (i / B) % B,
                b[2] * B + i / (B * B),
            ];
            let mut val = [0.0f32; 8];
            let mut col = [[0.0f32; 3]; 8];
            let mut ok = true;
            for (c, off) in CORNER.iter().enumerate() {
                match vol.sample(
                    [base[0] + off[0], base[1] + off[1], base[2] + off[2]],
                    min_weight,
                ) {
                    Some((v, cc)) => {
                        val[c] = v;
                        col[c] = cc;
                    }
                    None => {
                        ok = false;
                        break;
                    }
                }
            }
            if !ok {
                continue;
            }
            let inside = |c: usize| val[c] < 0.0;
            if (0..8).all(inside) || !(0..8).any(inside) {
                continue;
            }
            // Segments per face, from the crossing that leaves a positive run to the one that
            // enters it (walking the face counter-clockwise from outside).
            let mut segments: Vec<((usize, usize), (usize, usize))> = Vec::new();
            for f in &FACES {
                let mut entries = Vec::new();
                let mut exits = Vec::new();
                for k in 0..4 {
                    let (a, c) = (f[k], f[(k + 1) % 4]);
                    let e = if a < c { (a, c) } else { (c, a) };
                    match (inside(a), inside(c)) {
                        (true, false) => entries.push((k, e)),
                        (false, true) => exits.push((k, e)),
                        _ => {}
                    }
                }
                // Pair each entry with the next exit counter-clockwise: that closes one
                // positive run, so positive corners stay separated on ambiguous faces.
                for &(k, e_in) in &entries {
                    let (_, e_out) = (1..=4)
                        .map(|s| (k + s) % 4)
                        .find_map(|kk| exits.iter().find(|(x, _)| *x == kk).copied())
                        .expect("crossings pair up");
                    segments.push((e_out, e_in));
                }
            }
            // Chain segments into loops by shared edges.
            let mut used = vec![false; segments.len()];
            for s in 0..segments.len() {
                if used[s] {
                    continue;
                }
                let mut lp = vec![segments[s].0];
                let mut cur = segments[s].1;
                used[s] = true;
                while cur != lp[0] {
                    lp.push(cur);
                    let Some(n) = (0..segments.len()).find(|&t| !used[t] && segments[t].0 == cur)
                    else {
                        break;
                    };
                    used[n] = true;
                    cur = segments[n].1;
                }
                if lp.len() < 3 {
                    continue;
                }
                let ids: Vec<u32> = lp
                    .iter()
                    .map(|&(a, c)| {
                        let pa = [
                            base[0] + CORNER[a][0],
                            base[1] + CORNER[a][1],
                            base[2] + CORNER[a][2],
                        ];
                        let axis = (0..3).find(|&k| CORNER[a][k] != CORNER[c][k]).unwrap() as u8;
                        *edge_vertex.entry((pa, axis)).or_insert_with(|| {
                            let t = val[a] / (val[a] - val[c]);
                            let p = [0, 1, 2].map(|k| {
                                ((pa[k] as f32) + t * (CORNER[c][k] - CORNER[a][k]) as f32 + 0.5)
                                    * vol.voxel as f32
                            });
                            let cc = [0, 1, 2].map(|k| {
                                (col[a][k] + t * (col[c][k] - col[a][k]))
                                    .round()
                                    .clamp(0.0, 255.0) as u8
                            });
                            mesh.positions.push(p);
                            mesh.colors.push(cc);
                            mesh.positions.len() as u32 - 1
                        })
                    })
                    .collect();
                for k in 1..ids.len() - 1 {
                    mesh.triangles.push([ids[0], ids[k], ids[k + 1]]);
                }
            }
        }
    }
    mesh.compute_normals();
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sphere SDF sampled straight into the volume meshes to a closed sphere.
    #[test]
    fn marching_cubes_of_a_sphere_is_closed_and_accurate() {
        let voxel = 0.05;
        let mut vol = Volume {
            voxel,
            blocks: FixedMap::default(),
        };
        for bx in -4..4 {
            for by in -4..4 {
                for bz in -4..4 {
                    let mut blk = Block::new();
                    for i in 0..BV as i64 {
                        let p = [bx * B + i % B, by * B + (i / B) % B, bz * B + i / (B * B)];
                        let w = p.map(|c| (c as f64 + 0.5) * voxel);
                        let r = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
                        blk.tsdf[i as usize] = ((r - 1.0) / 0.2).clamp(-1.0, 1.0) as f32;
                        blk.weight[i as usize] = 1.0;
                    }
                    vol.blocks.insert([bx, by, bz], blk);
                }
            }
        }
        let mesh = marching_cubes(&vol, 1.0);
        assert!(
            crate::mesh::clean::is_watertight(&mesh),
            "closed and consistently oriented"
        );
        for p in &mesh.positions {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.0).abs() < 0.01, "radius {r}");
        }
        // Normals point outward (towards positive SDF).
        let out = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .filter(|(p, n)| p[0] * n[0] + p[1] * n[1] + p[2] * n[2] > 0.0)
            .count();
        assert!(
            out as f64 > 0.99 * mesh.positions.len() as f64,
            "{out} of {}",
            mesh.positions.len()
        );
    }
}
