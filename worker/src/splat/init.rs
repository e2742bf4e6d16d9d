//! The initial Gaussians (ARCHITECTURE.md, "Planar Gaussians"):
//!
//! - **MVS** (`init=mvs`): one planar Gaussian per fused MVS point — mean = the point, SH DC =
//!   RGB2SH(colour), the rotation that takes the local z axis (the shortest) onto the point's
//!   normal, scales (s, s, ε·s) with s = √(mean squared distance to the k nearest
//!   neighbours) and ε = `init_thickness`.
//! - **SfM** (`init=sfm`, the ablation): the sparse COLMAP points, isotropic scales s, identity
//!   rotation, as 3DGS initialises.
//!
//! MVS points cover only what MVS matched (inside masks, on texture). With
//! `init_fill_sparse`, the sparse points farther than 3× the fused points' median spacing from
//! every fused point are added as isotropic Gaussians, so the ground around a masked object or
//! a textureless wall starts with something to refine.
//!
//! Both start at opacity `init_opacity` (3DGS: 0.1). The input is voxel-thinned first (the
//! mean of the points in each voxel): with `init_footprint` > 0 to cubes that many training
//! pixels wide (MVS run at a larger size than the training images puts several points in
//! each training pixel, Gaussians the images cannot resolve), and above `max_splats` points
//! to the voxel size that leaves at most `max_splats` occupied.

use std::collections::HashMap;

use comvs_core::data::PointCloud;
use comvs_core::options::{InitMethod, TrainOptions};
use comvs_core::scene::{Capture, ViewGeometry};
use serde::Serialize;

use super::gaussians::{Gaussians, opacity_logit};
use super::knn::knn_squared_distances;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitError {
    #[error("no points to initialise from ({0})")]
    NoPoints(&'static str),
    #[error("point {index} has non-finite coordinates {point:?}")]
    NonFinitePoint { index: usize, point: [f32; 3] },
    #[error(
        "MVS initialisation needs a normal per point: the points have none (a fused.ply with nx ny nz)"
    )]
    NoNormals,
    #[error("point {index} has no usable normal ({normal:?})")]
    BadNormal { index: usize, normal: [f32; 3] },
}

#[derive(Debug, Clone, Serialize)]
pub struct InitStats {
    pub method: InitMethod,
    pub points_in: usize,
    pub splats: usize,
    /// The voxel the input was thinned with last (`init_footprint`, then `max_splats`).
    pub thinning_voxel: Option<f32>,
    /// A training pixel's footprint at the median point (with `init_footprint` > 0).
    pub pixel_footprint: Option<f32>,
    /// Median in-plane scale s.
    pub median_scale: f32,
}

/// The point set an initialisation starts from.
struct Seeds {
    positions: Vec<[f32; 3]>,
    /// Unit normal (a planar Gaussian) or none (isotropic).
    normals: Vec<Option<[f32; 3]>>,
    colors: Vec<[f32; 3]>,
}

/// Initial Gaussians by `opts.init`: from `cloud` (MVS, fused points with normals) or from the
/// capture's sparse points (SfM).
pub fn initial_gaussians(
    method: InitMethod,
    cloud: Option<&PointCloud>,
    capture: &Capture,
    opts: &TrainOptions,
) -> Result<(Gaussians, InitStats), InitError> {
    let seeds = match method {
        InitMethod::Mvs => {
            let mut s = mvs_seeds(cloud.ok_or(InitError::NoPoints("no fused points"))?)?;
            if opts.init_fill_sparse && !capture.points.is_empty() {
                fill_from_sparse(&mut s, &sfm_seeds(capture)?);
            }
            s
        }
        InitMethod::Sfm => sfm_seeds(capture)?,
    };
    let points_in = seeds.positions.len();
    let footprint = if opts.init_footprint > 0.0 {
        let views: Vec<ViewGeometry> = (0..capture.images.len())
            .map(|i| capture.view_geometry(i, opts.max_size))
            .collect();
        median_footprint(&seeds.positions, &views)
    } else {
        None
    };
    let footprint_voxel = footprint.map(|f| opts.init_footprint * f);
    let seeds = match footprint_voxel {
        Some(v) => thin_with(seeds, v),
        None => seeds,
    };
    let (seeds, voxel) = thin_to(seeds, opts.max_splats);
    let voxel = voxel.or(footprint_voxel);
    let d2 = knn_squared_distances(&seeds.positions, opts.knn as usize);
    let mut g = Gaussians::new(0);
    let logit = opacity_logit(opts.init_opacity);
    let mut scales = Vec::with_capacity(seeds.positions.len());
    for (i, p) in seeds.positions.iter().enumerate() {
        let s = if d2[i].is_empty() {
            1e-3
        } else {
            (d2[i].iter().sum::<f32>() / d2[i].len() as f32)
                .sqrt()
                .max(1e-7)
        };
        scales.push(s);
        let (rotation, thickness) = match seeds.normals[i] {
            Some(n) => (rotation_z_to(n), s * opts.init_thickness),
            None => ([1.0, 0.0, 0.0, 0.0], s),
        };
        g.push(
            *p,
            rotation,
            [s.ln(), s.ln(), thickness.ln()],
            logit,
            seeds.colors[i],
        );
    }
    scales.sort_by(f32::total_cmp);
    let stats = InitStats {
        method,
        points_in,
        splats: g.len(),
        thinning_voxel: voxel,
        pixel_footprint: footprint,
        median_scale: scales.get(scales.len() / 2).copied().unwrap_or(0.0),
    };
    Ok((g, stats))
}

fn check_finite(positions: &[[f32; 3]]) -> Result<(), InitError> {
    match positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        Some(index) => Err(InitError::NonFinitePoint {
            index,
            point: positions[index],
        }),
        None => Ok(()),
    }
}

fn mvs_seeds(cloud: &PointCloud) -> Result<Seeds, InitError> {
    if cloud.is_empty() {
        return Err(InitError::NoPoints("the fused point cloud is empty"));
    }
    check_finite(&cloud.positions)?;
    if cloud.normals.len() != cloud.len() {
        return Err(InitError::NoNormals);
    }
    let mut normals = Vec::with_capacity(cloud.len());
    for (index, &normal) in cloud.normals.iter().enumerate() {
        let l = normal.iter().map(|c| c * c).sum::<f32>().sqrt();
        if !(l.is_finite() && l > 1e-6) {
            return Err(InitError::BadNormal { index, normal });
        }
        normals.push(Some(normal.map(|c| c / l)));
    }
    let colors = if cloud.colors.len() == cloud.len() {
        cloud
            .colors
            .iter()
            .map(|c| c.map(|v| v as f32 / 255.0))
            .collect()
    } else {
        vec![[0.5; 3]; cloud.len()]
    };
    Ok(Seeds {
        positions: cloud.positions.clone(),
        normals,
        colors,
    })
}

fn sfm_seeds(capture: &Capture) -> Result<Seeds, InitError> {
    if capture.points.is_empty() {
        return Err(InitError::NoPoints(
            "the capture has no sparse points (init=sfm needs points3D)",
        ));
    }
    let positions: Vec<[f32; 3]> = capture
        .points
        .iter()
        .map(|p| p.xyz.map(|c| c as f32))
        .collect();
    check_finite(&positions)?;
    Ok(Seeds {
        colors: capture
            .points
            .iter()
            .map(|p| p.rgb.map(|v| v as f32 / 255.0))
            .collect(),
        normals: vec![None; positions.len()],
        positions,
    })
}

/// Adds the `sparse` seeds farther than 3× the median nearest-neighbour spacing of `seeds`
/// from all of them.
fn fill_from_sparse(seeds: &mut Seeds, sparse: &Seeds) {
    let mut d: Vec<f32> = knn_squared_distances(&seeds.positions, 1)
        .into_iter()
        .filter_map(|v| v.first().copied())
        .collect();
    if d.is_empty() {
        return;
    }
    d.sort_by(f32::total_cmp);
    let r = 3.0 * d[d.len() / 2].sqrt().max(1e-9);
    let key = |p: &[f32; 3]| p.map(|c| (c / r).floor() as i64);
    let mut cells: std::collections::HashSet<[i64; 3]> = std::collections::HashSet::new();
    for p in &seeds.positions {
        cells.insert(key(p));
    }
    for (i, p) in sparse.positions.iter().enumerate() {
        let k = key(p);
        let near = (-1..=1).any(|dx| {
            (-1..=1).any(|dy| (-1..=1).any(|dz| cells.contains(&[k[0] + dx, k[1] + dy, k[2] + dz])))
        });
        if !near {
            seeds.positions.push(*p);
            seeds.normals.push(None);
            seeds.colors.push(sparse.colors[i]);
        }
    }
}

/// The unit quaternion (w, x, y, z) rotating the z axis onto the direction of `n`.
pub fn rotation_z_to(n: [f32; 3]) -> [f32; 4] {
    // In f64: the arc's 1 + z·n cancels for normals near −z.
    let n = glam::DVec3::from_array(n.map(f64::from)).normalize();
    let q = glam::DQuat::from_rotation_arc(glam::DVec3::Z, n);
    [q.w, q.x, q.y, q.z].map(|c| c as f32)
}

/// The median over `positions` of a pixel's footprint (depth / focal length) in the nearest
/// of `views` that sees the point in its image; `None` when no view sees any.
fn median_footprint(positions: &[[f32; 3]], views: &[ViewGeometry]) -> Option<f32> {
    let mut f: Vec<f64> = positions
        .iter()
        .filter_map(|p| {
            let w = p.map(f64::from);
            views
                .iter()
                .filter_map(|v| {
                    let (px, z) = v.project(w)?;
                    v.contains(px).then(|| z / v.intrinsics.fx.max(1e-12))
                })
                .min_by(f64::total_cmp)
        })
        .collect();
    if f.is_empty() {
        return None;
    }
    let mid = f.len() / 2;
    let (_, m, _) = f.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m as f32)
}

/// The bounding box of `positions` and its diagonal.
fn bounds(positions: &[[f32; 3]]) -> ([f32; 3], f32) {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in positions {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let diagonal = (0..3)
        .map(|a| (hi[a] - lo[a]).powi(2))
        .sum::<f32>()
        .sqrt()
        .max(1e-6);
    (lo, diagonal)
}

fn voxel_key(p: &[f32; 3], lo: &[f32; 3], v: f32) -> [i64; 3] {
    std::array::from_fn(|a| ((p[a] - lo[a]) / v).floor() as i64)
}

/// Voxel-thins `seeds` to at most `max` points (the mean of each occupied voxel).
fn thin_to(seeds: Seeds, max: usize) -> (Seeds, Option<f32>) {
    if seeds.positions.len() <= max {
        return (seeds, None);
    }
    let (lo, diagonal) = bounds(&seeds.positions);
    let occupied = |v: f32| {
        let mut cells = std::collections::HashSet::new();
        for p in &seeds.positions {
            cells.insert(voxel_key(p, &lo, v));
        }
        cells.len()
    };
    // The smallest voxel (by bisection in log space) that leaves at most `max` occupied.
    let (mut small, mut large) = (diagonal * 1e-6, diagonal);
    for _ in 0..40 {
        let mid = (small * large).sqrt();
        if occupied(mid) > max {
            small = mid;
        } else {
            large = mid;
        }
    }
    (thin_with(seeds, large), Some(large))
}

/// The mean position, normal and colour of the `seeds` in each occupied voxel of side `v`.
fn thin_with(seeds: Seeds, v: f32) -> Seeds {
    if seeds.positions.is_empty() || v.is_nan() || v <= 0.0 {
        return seeds;
    }
    let (lo, _) = bounds(&seeds.positions);
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    // Per voxel: position, normal and colour sums, and the count.
    struct Sums([f64; 3], [f64; 3], [f64; 3], usize);
    let mut sums: Vec<Sums> = Vec::new();
    for i in 0..seeds.positions.len() {
        let k = voxel_key(&seeds.positions[i], &lo, v);
        let slot = *index.entry(k).or_insert_with(|| {
            sums.push(Sums([0.0; 3], [0.0; 3], [0.0; 3], 0));
            sums.len() - 1
        });
        let s = &mut sums[slot];
        for a in 0..3 {
            s.0[a] += seeds.positions[i][a] as f64;
            s.2[a] += seeds.colors[i][a] as f64;
            if let Some(nr) = seeds.normals[i] {
                s.1[a] += nr[a] as f64;
            }
        }
        s.3 += 1;
    }
    let mean = |v: [f64; 3], c: usize| v.map(|x| (x / c as f64) as f32);
    let positions = sums.iter().map(|s| mean(s.0, s.3)).collect();
    let colors = sums.iter().map(|s| mean(s.2, s.3)).collect();
    // A voxel with any planar seed stays planar; opposite normals that cancel keep z.
    let normals = sums
        .iter()
        .map(|s| {
            let l = s.1.iter().map(|c| c * c).sum::<f64>().sqrt();
            if s.1 == [0.0; 3] {
                None
            } else if l > 1e-9 {
                Some(s.1.map(|c| (c / l) as f32))
            } else {
                Some([0.0, 0.0, 1.0])
            }
        })
        .collect();
    Seeds {
        positions,
        normals,
        colors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::gaussians::{LOG_SCALE, OPACITY, ROTATION, SH, SH_C0, opacity_of};
    use comvs_core::geometry::{self, quat_to_rotation};
    use comvs_core::random::Rng;

    fn unit(rng: &mut Rng) -> [f32; 3] {
        loop {
            let v = [0, 1, 2].map(|_| rng.f64() * 2.0 - 1.0);
            let l = geometry::norm(v);
            if l > 0.1 && l <= 1.0 {
                return v.map(|c| (c / l) as f32);
            }
        }
    }

    #[test]
    fn the_rotation_maps_z_onto_the_normal() {
        let mut rng = Rng::new(4);
        let mut normals: Vec<[f32; 3]> = (0..2000).map(|_| unit(&mut rng)).collect();
        normals.extend([
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [0.0, 1e-4, -1.0],
            [1.0, 0.0, 0.0],
        ]);
        for n in normals {
            let q = rotation_z_to(n);
            let r = quat_to_rotation(q.map(|c| c as f64));
            let z = [r[0][2], r[1][2], r[2][2]];
            let n64 = geometry::normalize(n.map(|c| c as f64));
            assert!(geometry::distance(z, n64) < 1e-5, "{n:?} -> {z:?}");
        }
    }

    fn grid_cloud(spacing: f32, normal: [f32; 3]) -> PointCloud {
        let mut c = PointCloud::default();
        for i in 0..20 {
            for j in 0..20 {
                c.positions
                    .push([i as f32 * spacing, j as f32 * spacing, 0.0]);
                c.normals.push(normal);
                c.colors.push([255, 128, 0]);
            }
        }
        c
    }

    fn capture() -> Capture {
        Capture::open_with(
            comvs_core::testing::sample(),
            comvs_core::scene::ImageCheck::Header,
        )
        .unwrap()
    }

    #[test]
    fn planar_gaussians_follow_normals_and_neighbour_spacing() {
        let opts = TrainOptions {
            init_fill_sparse: false,
            ..TrainOptions::fast()
        };
        let cap = capture();
        for spacing in [0.01f32, 0.5] {
            let (g, stats) = initial_gaussians(
                InitMethod::Mvs,
                Some(&grid_cloud(spacing, [0.0, 0.0, 2.0])),
                &cap,
                &opts,
            )
            .unwrap();
            assert_eq!((g.len(), stats.splats, stats.points_in), (400, 400, 400));
            // Interior points: the 3 nearest are at the grid spacing.
            let r = g.record(10 * 20 + 10);
            let s = r[LOG_SCALE].exp();
            assert!(
                (s - spacing).abs() < 1e-4 * spacing.max(1.0),
                "{s} vs {spacing}"
            );
            assert!((r[LOG_SCALE + 2].exp() - spacing * opts.init_thickness).abs() < 1e-5);
            assert_eq!(&r[ROTATION..ROTATION + 4], &[1.0, 0.0, 0.0, 0.0]);
            // Colour through SH DC: 0.5 + C0·f = rgb.
            let red = 0.5 + SH_C0 as f32 * r[SH];
            assert!((red - 1.0).abs() < 1e-5, "{red}");
            let o = opacity_of(r[OPACITY]);
            assert!((o - 0.1).abs() < 1e-6);
        }
    }

    #[test]
    fn sparse_points_fill_where_mvs_found_none() {
        let cap = capture();
        let cloud = grid_cloud(0.01, [0.0, 0.0, 1.0]);
        let (g, stats) =
            initial_gaussians(InitMethod::Mvs, Some(&cloud), &cap, &TrainOptions::fast()).unwrap();
        assert_eq!(stats.points_in, g.len());
        let added = g.len() - cloud.len();
        assert!(added > 0 && added <= cap.points.len(), "{added}");
        // r = 3 × the grid spacing: what was added is farther than r from the grid, and all
        // that is farther than the 3 × 3 × 3 cells' reach was added.
        let r = 0.03f32;
        let dist = |p: [f32; 3]| {
            cloud
                .positions
                .iter()
                .map(|q| (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>().sqrt())
                .fold(f32::INFINITY, f32::min)
        };
        for i in cloud.len()..g.len() {
            let p = [g.record(i)[0], g.record(i)[1], g.record(i)[2]];
            assert!(dist(p) > r * 0.999, "{p:?}");
            assert_eq!(
                g.record(i)[LOG_SCALE],
                g.record(i)[LOG_SCALE + 2],
                "isotropic"
            );
        }
        let far = cap
            .points
            .iter()
            .filter(|p| dist(p.xyz.map(|c| c as f32)) > 2.0 * 3f32.sqrt() * r * 1.001)
            .count();
        assert!(added >= far, "{added} < {far}");
    }

    #[test]
    fn above_the_budget_points_are_voxel_thinned() {
        let opts = TrainOptions {
            max_splats: 100,
            init_fill_sparse: false,
            ..TrainOptions::fast()
        };
        let cap = capture();
        let (g, stats) = initial_gaussians(
            InitMethod::Mvs,
            Some(&grid_cloud(0.1, [0.0, 0.0, 1.0])),
            &cap,
            &opts,
        )
        .unwrap();
        assert!(g.len() <= 100 && g.len() >= 50, "{}", g.len());
        assert!(stats.thinning_voxel.is_some());
    }

    #[test]
    fn points_finer_than_a_training_pixel_are_thinned_to_its_footprint() {
        let cap = capture();
        let n = cap.points.len() as f64;
        let c = cap.points.iter().fold([0.0; 3], |s, p| {
            std::array::from_fn(|a| s[a] + p.xyz[a] / n)
        });
        // A training pixel's footprint at c, brute force: depth / fx in the nearest view
        // that sees c.
        let opts = TrainOptions::fast();
        let f = (0..cap.images.len())
            .filter_map(|i| {
                let v = cap.view_geometry(i, opts.max_size);
                let (px, z) = v.project(c)?;
                v.contains(px).then(|| z / v.intrinsics.fx)
            })
            .fold(f64::INFINITY, f64::min) as f32;
        assert!(f.is_finite());
        // A 20 × 20 grid around c, 1/8 of a footprint apart, one footprint per voxel: about
        // 2.5 footprints across, so 3 × 3 to 4 × 4 voxels.
        let d = f / 8.0;
        let mut cloud = grid_cloud(d, [0.0, 0.0, 1.0]);
        for p in &mut cloud.positions {
            *p = std::array::from_fn(|a| p[a] + c[a] as f32 - if a < 2 { 10.0 * d } else { 0.0 });
        }
        for (footprint, expect) in [(0.0, 400..=400), (1.0, 9..=16)] {
            let opts = TrainOptions {
                init_fill_sparse: false,
                init_footprint: footprint,
                ..TrainOptions::fast()
            };
            let (g, stats) = initial_gaussians(InitMethod::Mvs, Some(&cloud), &cap, &opts).unwrap();
            assert!(expect.contains(&g.len()), "{footprint}: {}", g.len());
            if footprint > 0.0 {
                let pf = stats.pixel_footprint.unwrap();
                // The grid's median point is within 10 d (1.3 footprints) of c: its nearest
                // depth differs from c's by far less than a percent at bunny-like distances.
                assert!((pf - f).abs() < 0.02 * f, "{pf} vs {f}");
                assert_eq!(stats.thinning_voxel, Some(pf));
                // The thinned Gaussians' scales follow the new spacing (≈ one footprint).
                let s = g.record(g.len() / 2)[LOG_SCALE].exp();
                assert!(s > 0.5 * f && s < 2.0 * f, "{s} vs {f}");
            } else {
                assert_eq!(stats.pixel_footprint, None);
            }
        }
    }

    #[test]
    fn sfm_init_is_isotropic_from_the_sparse_points() {
        let cap = capture();
        let (g, stats) =
            initial_gaussians(InitMethod::Sfm, None, &cap, &TrainOptions::fast()).unwrap();
        assert_eq!(stats.points_in, cap.points.len());
        let r = g.record(0);
        assert_eq!(r[LOG_SCALE], r[LOG_SCALE + 2]);
        assert_eq!(&r[ROTATION..ROTATION + 4], &[1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn bad_points_are_clear_errors() {
        let cap = capture();
        let opts = TrainOptions::fast();
        let mut c = grid_cloud(0.1, [0.0, 0.0, 1.0]);
        c.normals[5] = [f32::NAN, 0.0, 1.0];
        assert!(matches!(
            initial_gaussians(InitMethod::Mvs, Some(&c), &cap, &opts),
            Err(InitError::BadNormal { index: 5, .. })
        ));
        c.normals.clear();
        assert_eq!(
            initial_gaussians(InitMethod::Mvs, Some(&c), &cap, &opts).unwrap_err(),
            InitError::NoNormals
        );
        let mut c = grid_cloud(0.1, [0.0, 0.0, 1.0]);
        c.positions[2][0] = f32::INFINITY;
        assert!(matches!(
            initial_gaussians(InitMethod::Mvs, Some(&c), &cap, &opts),
            Err(InitError::NonFinitePoint { index: 2, .. })
        ));
        assert!(matches!(
            initial_gaussians(InitMethod::Mvs, Some(&PointCloud::default()), &cap, &opts),
            Err(InitError::NoPoints(_))
        ));
    }
}
