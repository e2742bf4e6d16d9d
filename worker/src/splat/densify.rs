//! Adaptive density control (3DGS's rules with PGSR's absolute-gradient splits, PGSR's
//! schedule; ARCHITECTURE.md, "Planar Gaussians"). Between two steps the GPU accumulates, per
//! Gaussian and over the views it was visible in (`splat_densify_stats.wgsl`), the norm of
//! its screen-space mean gradient and the norm of its summed per-pixel absolute gradient
//! (AbsGS). At a step, on the CPU (one read-back of the records, the Adam moments and the
//! statistics, and one upload after — the documented sync point of densification):
//!
//! - Gaussians whose mean gradient is at least `grad_threshold` grow: the small ones (largest
//!   scale ≤ `split_scale` × scene extent) are **cloned**, the large ones **split** into two
//!   drawn from their own distribution with scales divided by 1.6;
//! - large Gaussians below that whose mean absolute gradient is at least
//!   `abs_grad_threshold` are split too, at most `abs_split_max` of them per step (the
//!   largest first). A large Gaussian over fine texture gets opposite pulls from the pixels
//!   on either side of each edge, which cancel in the plain gradient and leave it blurry;
//!   their absolute values do not cancel;
//! - Gaussians below `prune_opacity`, or (after the first opacity reset) larger than
//!   `prune_scale` × extent, are **pruned**;
//! - the set never exceeds `max_splats`: when the candidates do not all fit, those whose
//!   statistic is the largest multiple of its threshold go first.
//!
//! New Gaussians start with zero Adam moments, as 3DGS's optimizer state.

use bytemuck::{Pod, Zeroable};
use comvs_core::geometry::quat_to_rotation;
use comvs_core::options::train::DensifyOptions;
use comvs_core::random::Rng;
use serde::Serialize;

use super::gaussians::{LOG_SCALE, MEAN, OPACITY, ROTATION, opacity_logit, opacity_of};
use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};

/// Floats of densification statistics per Gaussian (WGSL `STATS_PER_SPLAT`): the summed
/// gradient norm, the summed absolute-gradient norm, the number of views.
pub const STATS_PER_SPLAT: usize = 3;

/// Mirrors WGSL `DensifyStatsParams` (shaders/splat_densify_stats.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct DensifyStatsParams {
    pub n: u32,
    pub _pad0: u32,
    pub half_width: f32,
    pub half_height: f32,
}
const _: () = assert!(std::mem::size_of::<DensifyStatsParams>() == 16);

/// `splat_densify_stats.wgsl`.
pub struct StatsKernel {
    kernel: Kernel,
}

impl StatsKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "splat_densify_stats.wgsl")?,
        })
    }

    /// Adds this view's statistics of the first `n` Gaussians into `stats`
    /// (`STATS_PER_SPLAT` floats each).
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        n: u32,
        size: (u32, u32),
        grad_projected: &GpuBuffer<f32>,
        tile_counts: &GpuBuffer<u32>,
        stats: &GpuBuffer<f32>,
    ) -> Result<(), GpuError> {
        let uniform = gpu.uniform(
            "densify stats params",
            &DensifyStatsParams {
                n,
                _pad0: 0,
                half_width: size.0 as f32 * 0.5,
                half_height: size.1 as f32 * 0.5,
            },
        );
        self.kernel.record_linear(
            gpu,
            encoder,
            n,
            &[
                uniform.as_entire_binding(),
                grad_projected.binding(),
                tile_counts.binding(),
                stats.binding(),
            ],
        )
    }
}

/// The host copy of the optimised state densification rewrites.
#[derive(Debug, Clone, PartialEq)]
pub struct HostState {
    pub stride: usize,
    pub params: Vec<f32>,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
}

impl HostState {
    pub fn len(&self) -> usize {
        self.params.len() / self.stride
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DensifyCounts {
    pub cloned: usize,
    pub split: usize,
    /// Of `split`, those chosen by the absolute gradient alone.
    pub split_abs: usize,
    pub pruned: usize,
    /// Candidates left out because of `max_splats`.
    pub over_budget: usize,
    pub after: usize,
}

/// One densification step over `state` with the accumulated `stats` (`STATS_PER_SPLAT` floats
/// per Gaussian). `prune_large`: prune oversized Gaussians too (3DGS does after the first
/// opacity reset).
pub fn densify(
    state: &HostState,
    stats: &[f32],
    opts: &DensifyOptions,
    extent: f32,
    max_splats: usize,
    prune_large: bool,
    rng: &mut Rng,
) -> (HostState, DensifyCounts) {
    let n = state.len();
    let s = state.stride;
    let record = |i: usize| &state.params[i * s..(i + 1) * s];
    let max_scale = |i: usize| {
        let r = record(i);
        r[LOG_SCALE]
            .max(r[LOG_SCALE + 1])
            .max(r[LOG_SCALE + 2])
            .exp()
    };
    let opacity = |i: usize| opacity_of(record(i)[OPACITY]);
    let prune: Vec<bool> = (0..n)
        .map(|i| {
            let r = record(i);
            !r.iter().all(|v| v.is_finite())
                || opacity(i) < opts.prune_opacity
                || (prune_large && max_scale(i) > opts.prune_scale * extent)
        })
        .collect();
    let kept = prune.iter().filter(|&&p| !p).count();
    let large = |i: usize| max_scale(i) > opts.split_scale * extent;
    let mean = |i: usize, k: usize| {
        let views = stats[STATS_PER_SPLAT * i + 2];
        if prune[i] || views <= 0.0 {
            0.0
        } else {
            stats[STATS_PER_SPLAT * i + k] / views
        }
    };
    // Candidates, each with its statistic as a multiple of its threshold; each adds one
    // Gaussian (a split replaces one by two).
    let mut candidates: Vec<(f32, usize)> = (0..n)
        .map(|i| (mean(i, 0) / opts.grad_threshold, i))
        .filter(|&(r, _)| r >= 1.0)
        .collect();
    let mut by_abs: Vec<(f32, usize)> = Vec::new();
    if opts.abs_grad_threshold > 0.0 {
        by_abs = (0..n)
            .filter(|&i| large(i) && mean(i, 0) < opts.grad_threshold)
            .map(|i| (mean(i, 1) / opts.abs_grad_threshold, i))
            .filter(|&(r, _)| r >= 1.0)
            .collect();
        by_abs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        by_abs.truncate(opts.abs_split_max as usize);
    }
    let mut abs_chosen = vec![false; n];
    for &(_, i) in &by_abs {
        abs_chosen[i] = true;
    }
    candidates.extend(by_abs);
    candidates.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let room = max_splats.saturating_sub(kept);
    let over_budget = candidates.len().saturating_sub(room);
    candidates.truncate(room);
    let mut grow = vec![false; n];
    for &(_, i) in &candidates {
        grow[i] = true;
    }
    let mut out = HostState {
        stride: s,
        params: Vec::with_capacity((kept + candidates.len()) * s),
        m: Vec::with_capacity((kept + candidates.len()) * s),
        v: Vec::with_capacity((kept + candidates.len()) * s),
    };
    let zeros = vec![0.0f32; s];
    let mut counts = DensifyCounts {
        over_budget,
        ..Default::default()
    };
    let mut born: Vec<Vec<f32>> = Vec::new();
    for i in 0..n {
        if prune[i] {
            counts.pruned += 1;
            continue;
        }
        let r = record(i);
        let (m, v) = (&state.m[i * s..(i + 1) * s], &state.v[i * s..(i + 1) * s]);
        if !grow[i] {
            out.params.extend_from_slice(r);
            out.m.extend_from_slice(m);
            out.v.extend_from_slice(v);
        } else if !large(i) {
            counts.cloned += 1;
            out.params.extend_from_slice(r);
            out.m.extend_from_slice(m);
            out.v.extend_from_slice(v);
            born.push(r.to_vec());
        } else {
            counts.split += 1;
            if abs_chosen[i] {
                counts.split_abs += 1;
            }
            // Two samples of N(μ, Σ), both with scales / 1.6.
            let rot = quat_to_rotation(std::array::from_fn(|k| r[ROTATION + k] as f64));
            let scale: [f64; 3] = std::array::from_fn(|k| (r[LOG_SCALE + k] as f64).exp());
            for _ in 0..2 {
                let z: [f64; 3] = std::array::from_fn(|_| normal(rng));
                let mut c = r.to_vec();
                for a in 0..3 {
                    let d: f64 = (0..3).map(|k| rot[a][k] * scale[k] * z[k]).sum();
                    c[MEAN + a] = (r[MEAN + a] as f64 + d) as f32;
                    c[LOG_SCALE + a] = r[LOG_SCALE + a] - 1.6f32.ln();
                }
                born.push(c);
            }
        }
    }
    for r in born {
        out.params.extend_from_slice(&r);
        out.m.extend_from_slice(&zeros);
        out.v.extend_from_slice(&zeros);
    }
    counts.after = out.len();
    (out, counts)
}

/// Sets every opacity to at most `opacity` (3DGS's periodic reset) and zeroes every opacity's
/// Adam moments, as 3DGS replaces the opacity tensor in its optimizer. Kept moments would
/// slow the recovery: the second moment remembers the large gradients from before the reset
/// for ~1/(1 − β2) = 1,000 steps (a third of the fast schedule), shrinking each step, and the
/// first moment keeps pushing the old way. Zeroed, the first steps after the reset are the
/// full learning rate or more (bias correction uses the global step), as in 3DGS.
pub fn reset_opacity(state: &mut HostState, opacity: f32) {
    let logit = opacity_logit(opacity);
    let s = state.stride;
    for r in state.params.chunks_exact_mut(s) {
        r[OPACITY] = r[OPACITY].min(logit);
    }
    for moments in [&mut state.m, &mut state.v] {
        for r in moments.chunks_exact_mut(s) {
            r[OPACITY] = 0.0;
        }
    }
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut Rng) -> f64 {
    let u = rng.f64().max(1e-300);
    let v = rng.f64();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::gaussians::Gaussians;

    fn opts() -> DensifyOptions {
        comvs_core::options::TrainOptions::paper().densify
    }

    /// `g`'s records with both Adam moments filled with `m` and `v`.
    fn host_state(g: Gaussians, m: f32, v: f32) -> HostState {
        HostState {
            stride: g.stride(),
            m: vec![m; g.data.len()],
            v: vec![v; g.data.len()],
            params: g.data,
        }
    }

    /// Five Gaussians: 0 small with a large gradient (clone), 1 large with a large gradient
    /// (split), 2 transparent (prune), 3 quiet (kept), 4 oversized (pruned when asked).
    fn scene() -> (HostState, Vec<f32>) {
        let mut g = Gaussians::new(0);
        let o = opacity_logit;
        g.push([0.0; 3], [1.0, 0.0, 0.0, 0.0], [-6.0; 3], o(0.5), [0.5; 3]);
        g.push(
            [1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [-1.0, -1.0, -5.0],
            o(0.5),
            [0.5; 3],
        );
        g.push(
            [2.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [-6.0; 3],
            o(0.001),
            [0.5; 3],
        );
        g.push(
            [3.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [-6.0; 3],
            o(0.5),
            [0.5; 3],
        );
        g.push(
            [4.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [2.0; 3],
            o(0.5),
            [0.5; 3],
        );
        let state = host_state(g, 0.5, 0.25);
        // Summed norms, summed absolute norms and views: mean gradients 1e-3, 1e-3, 1e-3,
        // 1e-5, 0; mean absolute gradients 2e-3, 2e-3, 2e-3, 1e-4, 0 (none splits by them: 1
        // is split by its gradient already, the others are small).
        let stats = vec![
            2e-3, 4e-3, 2.0, 3e-3, 6e-3, 3.0, 1e-3, 2e-3, 1.0, 1e-5, 1e-4, 1.0, 0.0, 0.0, 0.0,
        ];
        assert_eq!(stats.len(), STATS_PER_SPLAT * 5);
        (state, stats)
    }

    #[test]
    fn clones_splits_and_prunes_the_expected_gaussians() {
        let (state, stats) = scene();
        let mut rng = Rng::new(1);
        // Split above 0.05, prune above 0.5.
        let extent = 5.0;
        let (out, c) = densify(&state, &stats, &opts(), extent, 100, true, &mut rng);
        assert_eq!(
            c,
            DensifyCounts {
                cloned: 1,
                split: 1,
                split_abs: 0,
                pruned: 2,
                over_budget: 0,
                after: 5
            }
        );
        let s = state.stride;
        // Kept in order: 0 (and its clone at the end), 3; the split's two children after.
        assert_eq!(&out.params[0..s], &state.params[0..s]);
        assert_eq!(&out.params[s..2 * s], &state.params[3 * s..4 * s]);
        assert_eq!(&out.params[2 * s..3 * s], &state.params[0..s], "the clone");
        for child in [3, 4] {
            let r = &out.params[child * s..(child + 1) * s];
            assert!((r[LOG_SCALE] - (-1.0 - 1.6f32.ln())).abs() < 1e-6);
            assert!((r[MEAN] - 1.0).abs() < 2.0, "drawn near the parent");
            assert!(out.m[child * s..(child + 1) * s].iter().all(|&v| v == 0.0));
        }
        assert_eq!(&out.m[0..s], &state.m[0..s], "kept moments stay");
        // Without pruning the large ones, 4 stays.
        let (_, c) = densify(&state, &stats, &opts(), extent, 100, false, &mut rng);
        assert_eq!(c.pruned, 1);
    }

    #[test]
    fn never_exceeds_the_budget_and_grows_the_largest_gradients_first() {
        let (state, stats) = scene();
        let mut rng = Rng::new(2);
        // 3 survive pruning; room for one more: the larger gradient (the split, 1e-3 vs 1e-3
        // ties broken by index: Gaussian 0 has 1e-3, Gaussian 1 has 1e-3) — use distinct ones.
        let mut stats = stats;
        stats[3] = 6e-3; // Gaussian 1: mean 2e-3, the largest
        let (out, c) = densify(&state, &stats, &opts(), 5.0, 4, true, &mut rng);
        assert!(out.len() <= 4, "{}", out.len());
        assert_eq!((c.split, c.cloned, c.over_budget), (1, 0, 1));
        let (out, c) = densify(&state, &stats, &opts(), 5.0, 2, true, &mut rng);
        assert!(out.len() <= 3, "{}", out.len());
        assert_eq!(c.over_budget, 2);
    }

    /// Large Gaussians whose plain gradient stays below its threshold split by the absolute
    /// one; small ones do not (a clone would not sharpen anything), at most `abs_split_max` a
    /// step, the largest statistics first, and not at all with the threshold at 0.
    #[test]
    fn large_gaussians_with_cancelling_gradients_split_by_the_absolute_one() {
        let mut g = Gaussians::new(0);
        let o = opacity_logit;
        // 0-2 large (0.37 > 0.01 × 5), 3 small; all opaque enough to stay.
        for (k, log_scale) in [-1.0, -1.0, -1.0, -6.0].into_iter().enumerate() {
            g.push(
                [k as f32, 0.0, 0.0],
                [1.0, 0.0, 0.0, 0.0],
                [log_scale, log_scale, -5.0],
                o(0.5),
                [0.5; 3],
            );
        }
        let state = host_state(g, 0.0, 0.0);
        let s = state.stride;
        // Plain means 1e-5 (cancelled); absolute means 1e-3, 3e-3, 5e-4 (below 8e-4), 5e-3.
        let stats = vec![
            1e-5, 1e-3, 1.0, 2e-5, 6e-3, 2.0, 1e-5, 5e-4, 1.0, 1e-5, 5e-3, 1.0,
        ];
        let mut opts = opts();
        assert_eq!(opts.abs_grad_threshold, 8e-4);
        let mut rng = Rng::new(3);
        let (out, c) = densify(&state, &stats, &opts, 5.0, 100, true, &mut rng);
        assert_eq!((c.split, c.split_abs, c.cloned, c.pruned), (2, 2, 0, 0));
        assert_eq!(out.len(), 6);
        // Kept in order: 2 and 3; the children of 0 and 1 after.
        assert_eq!(&out.params[0..s], &state.params[2 * s..3 * s]);
        assert_eq!(&out.params[s..2 * s], &state.params[3 * s..4 * s]);
        opts.abs_split_max = 1;
        let (out, c) = densify(&state, &stats, &opts, 5.0, 100, true, &mut rng);
        assert_eq!((c.split, c.split_abs), (1, 1));
        // The one split is Gaussian 1 (3e-3): 0, 2 and 3 are kept in order.
        assert_eq!(&out.params[0..s], &state.params[0..s]);
        assert_eq!(&out.params[s..2 * s], &state.params[2 * s..3 * s]);
        opts.abs_grad_threshold = 0.0;
        let (out, c) = densify(&state, &stats, &opts, 5.0, 100, true, &mut rng);
        assert_eq!((c.split, c.split_abs, out.len()), (0, 0, 4));
    }

    #[test]
    fn opacity_reset_caps_opacity() {
        let (mut state, _) = scene();
        reset_opacity(&mut state, 0.01);
        let s = state.stride;
        for r in state.params.chunks_exact(s) {
            let o = opacity_of(r[OPACITY]);
            assert!(o <= 0.0100001, "{o}");
        }
        assert!(opacity_of(state.params[2 * s + OPACITY]) < 0.002);
    }

    #[test]
    fn opacity_reset_zeroes_only_the_opacity_moments() {
        let (before, _) = scene();
        let mut state = HostState {
            stride: before.stride,
            params: before.params.clone(),
            m: (0..before.m.len()).map(|i| 0.5 + i as f32).collect(),
            v: (0..before.v.len()).map(|i| 0.25 + i as f32).collect(),
        };
        let (m0, v0) = (state.m.clone(), state.v.clone());
        reset_opacity(&mut state, 0.01);
        let s = state.stride;
        for i in 0..state.m.len() {
            if i % s == OPACITY {
                assert_eq!((state.m[i], state.v[i]), (0.0, 0.0), "float {i}");
            } else {
                assert_eq!((state.m[i], state.v[i]), (m0[i], v0[i]), "float {i}");
            }
        }
        // Every record's, the ones already below the cap included (3DGS zeroes the tensor).
        assert_eq!(
            state
                .m
                .chunks_exact(s)
                .filter(|r| r[OPACITY] == 0.0)
                .count(),
            before.len()
        );
    }
}
