//! Source-view selection (ARCHITECTURE.md, "Source views"): for each reference view, a ranked list of up to K
//! source views that see the same surface from a useful angle.
//!
//! Both methods reduce to the same computation over a set of 3D points and, per point, the
//! views that see it:
//! - **co-visibility**: the capture's sparse points and their tracks;
//! - **frustum overlap** (no sparse points): points sampled inside each view's frustum over an
//!   estimated depth range, seen by a view when they project inside it within its own range.
//!
//! For each pair (i, j): s_ij = |Q_i ∩ Q_j| / min(|Q_i|, |Q_j|); θ_ij = the median triangulation
//! angle over the shared points; b_ij = baseline / median depth of the shared points in view i.
//! Pairs with θ outside [3°, 60°], b outside [0.01, 1.5] (PGSR's neighbour rule) or too few
//! shared points are rejected. The score Φ_ij = s_ij · w(θ_ij), with w a Gaussian around the best
//! angle (12°) that falls off faster below it than above (small angles give poor depth).
//! The TopK with Φ ≥ τ are kept, best first.

use std::collections::HashMap;

use comvs_core::geometry::{self, Vec3};
use comvs_core::options::ViewSelectionOptions;
use comvs_core::scene::{Capture, ViewGeometry};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectionMethod {
    Covisibility,
    FrustumOverlap,
}

impl SelectionMethod {
    pub fn name(self) -> &'static str {
        match self {
            Self::Covisibility => "covisibility",
            Self::FrustumOverlap => "frustum_overlap",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SourceView {
    /// Index into the capture's images.
    pub index: usize,
    /// Φ_ij.
    pub score: f64,
    /// s_ij.
    pub overlap: f64,
    pub shared_points: u32,
    /// Median triangulation angle in degrees.
    pub angle_deg: f64,
    /// Baseline over median depth.
    pub baseline_ratio: f64,
}

#[derive(Debug, Clone)]
pub struct ViewSelection {
    pub method: SelectionMethod,
    /// Per reference view, its source views, best first.
    pub sources: Vec<Vec<SourceView>>,
}

/// Selects source views for every image of the capture, using sparse points when there are.
pub fn select_source_views(
    capture: &Capture,
    views: &[ViewGeometry],
    opts: &ViewSelectionOptions,
) -> ViewSelection {
    let has_tracks = capture.points.iter().any(|p| p.views.len() >= 2);
    if has_tracks {
        let points: Vec<Vec3> = capture.points.iter().map(|p| p.xyz).collect();
        let seen_by: Vec<&[u32]> = capture.points.iter().map(|p| &p.views[..]).collect();
        ViewSelection {
            method: SelectionMethod::Covisibility,
            sources: rank(views, &points, &seen_by, opts),
        }
    } else {
        let (points, seen_by) = frustum_samples(views);
        let seen: Vec<&[u32]> = seen_by.iter().map(|v| &v[..]).collect();
        ViewSelection {
            method: SelectionMethod::FrustumOverlap,
            sources: rank(views, &points, &seen, opts),
        }
    }
}

/// Up to this many shared points per pair give the median angle and depths.
const ANGLE_SAMPLES: usize = 64;

#[derive(Default)]
struct PairStats {
    shared: u32,
    /// The sampled points: the ANGLE_SAMPLES with the smallest hash of their coordinates, so
    /// the sample (and the score) does not depend on the order a tool wrote the points in.
    keys: Vec<u64>,
    angles: Vec<f32>,
    /// Depths of the shared points in the lower-indexed view and the higher one.
    depths: [Vec<f32>; 2],
}

impl PairStats {
    /// Where a point with `key` goes in the sample: appended, replacing the largest key, or
    /// not at all.
    fn slot(&self, key: u64) -> Option<usize> {
        if self.keys.len() < ANGLE_SAMPLES {
            return Some(self.keys.len());
        }
        let (at, &max) = self
            .keys
            .iter()
            .enumerate()
            .max_by_key(|&(_, k)| *k)
            .expect("a full sample");
        (key < max).then_some(at)
    }
}

/// An order-independent pseudo-random key of a point's coordinates (splitmix64 of the bits).
fn point_key(p: Vec3) -> u64 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for c in p {
        h ^= c.to_bits();
        h = h.wrapping_add(0x9e37_79b9_7f4a_7c15);
        h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h ^= h >> 31;
    }
    h
}

fn rank(
    views: &[ViewGeometry],
    points: &[Vec3],
    seen_by: &[&[u32]],
    opts: &ViewSelectionOptions,
) -> Vec<Vec<SourceView>> {
    let n = views.len();
    let centres: Vec<Vec3> = views.iter().map(|v| v.pose.centre()).collect();
    let mut counts = vec![0u32; n];
    let mut pairs: HashMap<(u32, u32), PairStats> = HashMap::new();
    for (p, vs) in points.iter().zip(seen_by) {
        for &v in vs.iter() {
            counts[v as usize] += 1;
        }
        let key = point_key(*p);
        for (a, &i) in vs.iter().enumerate() {
            for &j in &vs[a + 1..] {
                let (i, j) = (i.min(j), i.max(j));
                let s = pairs.entry((i, j)).or_default();
                s.shared += 1;
                let Some(at) = s.slot(key) else {
                    continue;
                };
                let ri = geometry::sub(centres[i as usize], *p);
                let rj = geometry::sub(centres[j as usize], *p);
                let sample = (
                    geometry::angle_between(ri, rj).to_degrees() as f32,
                    views[i as usize].pose.to_camera(*p)[2] as f32,
                    views[j as usize].pose.to_camera(*p)[2] as f32,
                );
                if at == s.keys.len() {
                    s.keys.push(key);
                    s.angles.push(sample.0);
                    s.depths[0].push(sample.1);
                    s.depths[1].push(sample.2);
                } else {
                    s.keys[at] = key;
                    s.angles[at] = sample.0;
                    s.depths[0][at] = sample.1;
                    s.depths[1][at] = sample.2;
                }
            }
        }
    }

    let mut sources = vec![Vec::new(); n];
    for ((i, j), mut s) in pairs {
        let (i, j) = (i as usize, j as usize);
        if (s.shared as usize) < opts.min_shared_points {
            continue;
        }
        let angle = median(&mut s.angles);
        if !(opts.min_angle_deg..=opts.max_angle_deg).contains(&angle) {
            continue;
        }
        let overlap = s.shared as f64 / counts[i].min(counts[j]).max(1) as f64;
        let sigma = if angle < opts.best_angle_deg {
            opts.angle_sigma_low_deg
        } else {
            opts.angle_sigma_high_deg
        };
        let score =
            overlap * (-(angle - opts.best_angle_deg).powi(2) / (2.0 * sigma * sigma)).exp();
        if score < opts.min_score {
            continue;
        }
        let baseline = geometry::distance(centres[i], centres[j]);
        for (r, src, side) in [(i, j, 0), (j, i, 1)] {
            let depth = median(&mut s.depths[side]).max(f64::MIN_POSITIVE);
            let ratio = baseline / depth;
            if (opts.min_baseline_ratio..=opts.max_baseline_ratio).contains(&ratio) {
                sources[r].push(SourceView {
                    index: src,
                    score,
                    overlap,
                    shared_points: s.shared,
                    angle_deg: angle,
                    baseline_ratio: ratio,
                });
            }
        }
    }
    for list in &mut sources {
        list.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.index.cmp(&b.index)));
        list.truncate(opts.max_source_views);
    }
    sources
}

fn median(v: &mut [f32]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, f32::total_cmp);
    v[mid] as f64
}

/// Grid of sample pixels and depths per view for frustum overlap.
const SAMPLE_COLS: u32 = 12;
const SAMPLE_ROWS: u32 = 9;
const SAMPLE_DEPTHS: u32 = 6;
/// Margin around the estimated depth range, and the range used when nothing converges.
const DEPTH_MARGIN: f64 = 1.25;
const DEPTH_RANGE_FACTOR: f64 = 2.0;

/// Points sampled in every view's truncated frustum, and the views that see each of them.
fn frustum_samples(views: &[ViewGeometry]) -> (Vec<Vec3>, Vec<Vec<u32>>) {
    let ranges = depth_ranges(views);
    let mut points = Vec::new();
    for (v, &(near, far)) in views.iter().zip(&ranges) {
        let rot_t = geometry::transpose(&v.pose.rotation);
        let centre = v.pose.centre();
        for r in 0..SAMPLE_ROWS {
            for c in 0..SAMPLE_COLS {
                let x = (c as f64 + 0.5) / SAMPLE_COLS as f64 * v.width as f64;
                let y = (r as f64 + 0.5) / SAMPLE_ROWS as f64 * v.height as f64;
                let ray = v.intrinsics.unproject(x, y);
                for k in 0..SAMPLE_DEPTHS {
                    let t = (k as f64 + 0.5) / SAMPLE_DEPTHS as f64;
                    let z = near * (far / near).powf(t);
                    let cam = geometry::scale(ray, z);
                    points.push(geometry::add(geometry::mat_vec(&rot_t, cam), centre));
                }
            }
        }
    }
    let seen_by = points
        .iter()
        .map(|&p| {
            views
                .iter()
                .zip(&ranges)
                .enumerate()
                .filter(|(_, (v, (near, far)))| {
                    v.project(p)
                        .is_some_and(|(px, z)| v.contains(px) && z >= *near && z <= *far)
                })
                .map(|(k, _)| k as u32)
                .collect()
        })
        .collect();
    (points, seen_by)
}

/// Estimated depth range of what each camera looks at, from where its optical axis passes
/// closest to the other cameras' axes (an orbit converges on the object; aerial obliques cross
/// the nadir axes at the ground): the 10th–90th percentile of those depths with a margin.
/// Views with no converging partner (a parallel nadir grid alone) get a range around the
/// median depth of the others, or around the extent of the camera centres.
pub fn depth_ranges(views: &[ViewGeometry]) -> Vec<(f64, f64)> {
    let centres: Vec<Vec3> = views.iter().map(|v| v.pose.centre()).collect();
    let axes: Vec<Vec3> = views.iter().map(|v| v.pose.viewing_direction()).collect();
    let mut range: Vec<Option<(f64, f64, f64)>> = vec![None; views.len()];
    for i in 0..views.len() {
        let mut ds = Vec::new();
        for j in 0..views.len() {
            if i == j {
                continue;
            }
            if let Some((di, dj, gap)) = closest_approach(centres[i], axes[i], centres[j], axes[j])
            {
                let angle = geometry::angle_between(axes[i], axes[j]).to_degrees();
                if di > 0.0 && dj > 0.0 && angle > 3.0 && gap < 0.25 * di {
                    ds.push(di);
                }
            }
        }
        if !ds.is_empty() {
            ds.sort_by(f64::total_cmp);
            let q = |f: f64| ds[((ds.len() - 1) as f64 * f).round() as usize];
            range[i] = Some((q(0.1) / DEPTH_MARGIN, q(0.5), q(0.9) * DEPTH_MARGIN));
        }
    }
    let mut known: Vec<f32> = range.iter().flatten().map(|r| r.1 as f32).collect();
    let fallback = if known.is_empty() {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for c in &centres {
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        geometry::distance(lo, hi).max(1e-6)
    } else {
        median(&mut known)
    };
    range
        .into_iter()
        .map(|r| match r {
            Some((near, _, far)) => (near, far),
            None => (fallback / DEPTH_RANGE_FACTOR, fallback * DEPTH_RANGE_FACTOR),
        })
        .collect()
}

/// Parameters along two rays c + t·d of their closest points, and the gap between them.
fn closest_approach(c1: Vec3, d1: Vec3, c2: Vec3, d2: Vec3) -> Option<(f64, f64, f64)> {
    let w = geometry::sub(c1, c2);
    let (a, b, c) = (
        geometry::dot(d1, d1),
        geometry::dot(d1, d2),
        geometry::dot(d2, d2),
    );
    let (d, e) = (geometry::dot(d1, w), geometry::dot(d2, w));
    let denom = a * c - b * b;
    if denom.abs() < 1e-12 {
        return None;
    }
    let t1 = (b * e - c * d) / denom;
    let t2 = (a * e - b * d) / denom;
    let p1 = geometry::add(c1, geometry::scale(d1, t1));
    let p2 = geometry::add(c2, geometry::scale(d2, t2));
    Some((t1, t2, geometry::distance(p1, p2)))
}
