//! Planar Gaussian training parameters (ARCHITECTURE.md, "Planar Gaussians"). `paper` is
//! PGSR's schedule over 30,000 iterations; `fast` is the same schedule scaled to 3,000
//! iterations at ≤ 320 px for CPU machines and tests. Iteration numbers of the schedule are
//! absolute (not fractions), so a user who changes `iterations` keeps the rest or sets it too.

use serde::{Deserialize, Serialize};

use super::{
    OptionError, Validate, check_max_size, check_non_negative, check_positive, check_range,
};

/// How the Gaussians start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitMethod {
    /// One flat Gaussian per fused MVS point, its short axis along the point's normal.
    Mvs,
    /// The ablation: the sparse COLMAP points, isotropic, as 3DGS initialises.
    Sfm,
}

/// Per-group learning rates (Adam).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningRates {
    /// Position at iteration 0 and at the end (exponential decay between), times the scene
    /// extent (the radius of the camera centres around their mean, ×1.1, as 3DGS).
    pub position_start: f32,
    pub position_end: f32,
    pub scale: f32,
    pub rotation: f32,
    pub opacity: f32,
    /// SH DC term; higher bands take a twentieth of it.
    pub sh_dc: f32,
    /// The background colour renders are composited over for the losses (learned: a sky
    /// or a studio backdrop has no points to put Gaussians on).
    pub background: f32,
    pub epsilon: f32,
}

/// Weights of the loss terms (λ) and the iteration each one starts at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossWeights {
    /// L_rgb = (1 − λ)·L1 + λ·(1 − SSIM).
    pub dssim: f32,
    /// Flattening: mean smallest scale of the visible Gaussians.
    pub flatten: f32,
    /// Edge-aware depth–normal consistency.
    pub depth_normal: f32,
    pub depth_normal_from: u32,
    /// The PatchMatch depth target (robust L1), fed by mutual supervision.
    pub patchmatch: f32,
    pub patchmatch_from: u32,
    /// Multi-view photometric NCC through the plane homography.
    pub multiview_photometric: f32,
    /// Multi-view geometric forward–backward reprojection error.
    pub multiview_geometric: f32,
    pub multiview_from: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DensifyOptions {
    pub from: u32,
    pub until: u32,
    pub every: u32,
    /// Clone or split Gaussians whose mean view-space positional gradient exceeds this.
    pub grad_threshold: f32,
    /// Also split large Gaussians whose mean absolute view-space gradient exceeds this
    /// (AbsGS's statistic, which PGSR densifies by: each pixel's gradient taken by absolute
    /// value before the sum, so pixels pulling a blurry Gaussian in opposite directions do not
    /// cancel; PGSR: 8e-4). 0 turns it off, as in options written before it existed.
    #[serde(default)]
    pub abs_grad_threshold: f32,
    /// At most this many splits by `abs_grad_threshold` per densification step, those with
    /// the largest statistic first (PGSR: 50,000).
    #[serde(default)]
    pub abs_split_max: u32,
    /// Split (rather than clone) when the largest scale exceeds this fraction of the scene
    /// extent (3DGS: 0.01).
    pub split_scale: f32,
    /// Prune Gaussians whose opacity falls below this.
    pub prune_opacity: f32,
    /// Prune Gaussians larger than this fraction of the scene extent (3DGS: 0.1).
    pub prune_scale: f32,
    /// Reset every opacity to at most `reset_opacity` this often (0: never).
    pub opacity_reset_every: u32,
    pub reset_opacity: f32,
}

/// The PatchMatch rounds of mutual supervision (DESIGN.md §1 step 3): the first at
/// `loss.patchmatch_from`, then every `every` iterations up to `until` (paper: 3k, 6k, 9k,
/// 12k, 15k). Each round renders depth + normal for every training view, refines them with
/// seeded PatchMatch and makes the pixels that pass the multi-view consistency filter with a
/// confidence above `min_confidence` L_pm's target until the next round; after the last
/// round the target stays fixed. `loss.patchmatch = 0` turns the rounds off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefineRounds {
    pub every: u32,
    pub until: u32,
    pub min_confidence: f32,
}

impl Default for RefineRounds {
    fn default() -> Self {
        TrainOptions::paper().refine
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainOptions {
    pub iterations: u32,
    /// Longer side of the training images (paper: 1600, the MVS size; fast: 320).
    pub max_size: u32,
    pub init: InitMethod,
    /// Highest SH degree; the degree starts at 0 and rises by one every `sh_increase_every`.
    pub sh_degree: u32,
    pub sh_increase_every: u32,
    /// Most Gaussians: the initial points are voxel-thinned above it, densification stops
    /// at it.
    pub max_splats: usize,
    /// In-plane scale from the mean distance to this many nearest neighbours.
    pub knn: u32,
    /// The initial thickness ε of a planar Gaussian as a fraction of its in-plane scale.
    pub init_thickness: f32,
    /// Opacity every Gaussian starts with (3DGS: 0.1).
    pub init_opacity: f32,
    /// With MVS init, add the sparse points MVS found nothing near (isotropic).
    pub init_fill_sparse: bool,
    /// Voxel-thin the initial points to one per cube this many training pixels wide (a
    /// pixel's footprint at the median point's nearest-view depth); 0 keeps them all. MVS at
    /// a larger size than the training images gives several points per training pixel.
    #[serde(default)]
    pub init_footprint: f32,
    pub lr: LearningRates,
    pub loss: LossWeights,
    pub densify: DensifyOptions,
    #[serde(default)]
    pub refine: RefineRounds,
    /// Pixels sampled per iteration for the multi-view losses (PGSR: 102,400).
    pub multiview_pixels: u32,
    /// Side of the grey patch the multi-view NCC compares (PGSR: 7).
    pub ncc_patch: u32,
    /// Pixels whose forward–backward reprojection error exceeds this are left out of the
    /// multi-view photometric term.
    pub multiview_max_error_px: f32,
    /// Every Nth image is held out for evaluation (the LLFF convention: 8); 0 holds none out.
    pub test_every: u32,
    /// Loss scalars are read back (and the progress reported) this often.
    pub log_every: u32,
    /// The held-out views are scored this often (0: at the start and the end only), for the
    /// held-out PSNR curve; each evaluation renders and reads back every held-out view.
    pub eval_every: u32,
    /// A resumable checkpoint is written this often (0: only at the end).
    pub checkpoint_every: u32,
    pub seed: u64,
}

impl TrainOptions {
    /// PGSR's schedule: 30,000 iterations, densification 1,000–15,000 every 200.
    pub fn paper() -> Self {
        Self {
            iterations: 30_000,
            max_size: 1600,
            init: InitMethod::Mvs,
            sh_degree: 3,
            sh_increase_every: 1000,
            max_splats: 3_000_000,
            knn: 3,
            init_thickness: 0.01,
            init_opacity: 0.1,
            init_fill_sparse: true,
            init_footprint: 0.0,
            lr: LearningRates {
                position_start: 4e-5,
                position_end: 1.6e-6,
                scale: 1e-3,
                rotation: 1e-3,
                opacity: 0.05,
                sh_dc: 2.5e-3,
                background: 1e-2,
                epsilon: 1e-15,
            },
            loss: LossWeights {
                dssim: 0.2,
                flatten: 100.0,
                depth_normal: 0.015,
                depth_normal_from: 7000,
                patchmatch: 0.3,
                patchmatch_from: 3000,
                multiview_photometric: 0.15,
                multiview_geometric: 0.03,
                multiview_from: 7000,
            },
            densify: DensifyOptions {
                from: 1000,
                until: 15_000,
                every: 200,
                grad_threshold: 2e-4,
                abs_grad_threshold: 8e-4,
                abs_split_max: 50_000,
                split_scale: 0.01,
                prune_opacity: 0.005,
                prune_scale: 0.1,
                opacity_reset_every: 3000,
                reset_opacity: 0.01,
            },
            refine: RefineRounds {
                every: 3000,
                until: 15_000,
                min_confidence: 0.7,
            },
            multiview_pixels: 102_400,
            ncc_patch: 7,
            multiview_max_error_px: 1.0,
            test_every: 8,
            log_every: 100,
            eval_every: 0,
            checkpoint_every: 5000,
            seed: 1,
        }
    }

    /// The paper's schedule scaled by 1/10 (3,000 iterations), SH degree 1, fewer splats.
    pub fn fast() -> Self {
        let p = Self::paper();
        let s = |i: u32| i / 10;
        Self {
            iterations: s(p.iterations),
            max_size: 320,
            sh_degree: 1,
            sh_increase_every: s(p.sh_increase_every),
            max_splats: 300_000,
            // Adam moves a parameter by about its learning rate a step, and this schedule
            // has a tenth of the steps: at PGSR's 1e-3 the log-scales cannot flatten the
            // sparse points' isotropic Gaussians or shrink blurry ones in 3,000 iterations.
            // 3DGS's own rate (bunny: held-out SSIM 0.919 → 0.948; README).
            lr: LearningRates {
                scale: 5e-3,
                ..p.lr
            },
            loss: LossWeights {
                depth_normal_from: s(p.loss.depth_normal_from),
                patchmatch_from: s(p.loss.patchmatch_from),
                multiview_from: s(p.loss.multiview_from),
                ..p.loss
            },
            densify: DensifyOptions {
                from: s(p.densify.from),
                until: s(p.densify.until),
                every: 50,
                opacity_reset_every: s(p.densify.opacity_reset_every),
                abs_split_max: s(p.densify.abs_split_max),
                ..p.densify
            },
            refine: RefineRounds {
                every: s(p.refine.every),
                until: s(p.refine.until),
                ..p.refine
            },
            multiview_pixels: 16_384,
            log_every: 50,
            checkpoint_every: 1000,
            ..p
        }
    }

    /// The paper's schedule scaled by 1/200 (150 iterations) at ≤ 128 px with ≤ 10,000
    /// splats and three PatchMatch rounds (after 15, 45, 75): the whole method on the bundled
    /// sample in minutes on a CPU, for the quick start and end-to-end tests. Not a quality
    /// setting.
    pub fn quick() -> Self {
        let p = Self::paper();
        let s = |i: u32| i / 200;
        Self {
            iterations: s(p.iterations),
            max_size: 128,
            sh_degree: 0,
            sh_increase_every: 0,
            max_splats: 10_000,
            loss: LossWeights {
                depth_normal_from: s(p.loss.depth_normal_from),
                patchmatch_from: s(p.loss.patchmatch_from),
                multiview_from: s(p.loss.multiview_from),
                ..p.loss
            },
            densify: DensifyOptions {
                from: s(p.densify.from),
                until: s(p.densify.until),
                every: 15,
                opacity_reset_every: 0,
                abs_split_max: s(p.densify.abs_split_max),
                ..p.densify
            },
            refine: RefineRounds {
                every: 2 * s(p.refine.every),
                until: s(p.refine.until),
                ..p.refine
            },
            multiview_pixels: 4096,
            log_every: 15,
            checkpoint_every: 0,
            ..p
        }
    }

    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "fast" => Some(Self::fast()),
            "quick" => Some(Self::quick()),
            _ => None,
        }
    }

    /// Whether mutual supervision runs (L_pm with PatchMatch rounds).
    pub fn mutual_supervision(&self) -> bool {
        self.loss.patchmatch > 0.0
    }

    /// Whether a PatchMatch round runs after iteration `it`.
    pub fn refine_round_after(&self, it: u32) -> bool {
        let first = self.loss.patchmatch_from.max(1);
        self.mutual_supervision()
            && it >= first
            && it <= self.refine.until
            && it < self.iterations
            && (self.refine.every == 0 && it == first
                || self.refine.every > 0 && (it - first).is_multiple_of(self.refine.every))
    }

    /// The learning rate of the positions at `iteration` (log-linear from start to end),
    /// before the scene-extent factor.
    pub fn position_lr(&self, iteration: u32) -> f32 {
        let t = (iteration as f64 / self.iterations.max(1) as f64).clamp(0.0, 1.0);
        let (a, b) = (self.lr.position_start as f64, self.lr.position_end as f64);
        (a.ln() * (1.0 - t) + b.ln() * t).exp() as f32
    }

    /// The SH degree in use at `iteration`.
    pub fn sh_degree_at(&self, iteration: u32) -> u32 {
        match self.sh_increase_every {
            0 => self.sh_degree,
            k => (iteration / k).min(self.sh_degree),
        }
    }
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self::paper()
    }
}

impl Validate for TrainOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("iterations", self.iterations, 1, 1_000_000)?;
        check_max_size("max_size", self.max_size)?;
        check_range("sh_degree", self.sh_degree, 0, 3)?;
        check_range("max_splats", self.max_splats, 1, 50_000_000)?;
        check_range("knn", self.knn, 1, 64)?;
        check_range("init_thickness", self.init_thickness, 1e-6, 1.0)?;
        check_range("init_opacity", self.init_opacity, 1e-4, 0.9999)?;
        check_range("init_footprint", self.init_footprint, 0.0, 100.0)?;
        self.lr.validate().map_err(|e| e.within("lr"))?;
        self.loss.validate().map_err(|e| e.within("loss"))?;
        self.densify.validate().map_err(|e| e.within("densify"))?;
        check_range(
            "refine.min_confidence",
            self.refine.min_confidence,
            0.0,
            1.0,
        )?;
        check_range("multiview_pixels", self.multiview_pixels, 0, 16_777_216)?;
        if self.ncc_patch.is_multiple_of(2) || !(3..=15).contains(&self.ncc_patch) {
            return Err(OptionError::new(
                "ncc_patch",
                format!("must be odd and in [3, 15], got {}", self.ncc_patch),
            ));
        }
        check_positive("multiview_max_error_px", self.multiview_max_error_px as f64)?;
        check_range("test_every", self.test_every, 0, 10_000)?;
        check_range("log_every", self.log_every, 1, 1_000_000)?;
        Ok(())
    }
}

impl Validate for LearningRates {
    fn validate(&self) -> Result<(), OptionError> {
        for (key, v) in [
            ("position_start", self.position_start),
            ("position_end", self.position_end),
            ("scale", self.scale),
            ("rotation", self.rotation),
            ("opacity", self.opacity),
            ("sh_dc", self.sh_dc),
            ("background", self.background),
            ("epsilon", self.epsilon),
        ] {
            check_positive(key, v as f64)?;
        }
        Ok(())
    }
}

impl Validate for LossWeights {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("dssim", self.dssim, 0.0, 1.0)?;
        for (key, v) in [
            ("flatten", self.flatten),
            ("depth_normal", self.depth_normal),
            ("patchmatch", self.patchmatch),
            ("multiview_photometric", self.multiview_photometric),
            ("multiview_geometric", self.multiview_geometric),
        ] {
            check_non_negative(key, v as f64)?;
        }
        Ok(())
    }
}

impl Validate for DensifyOptions {
    fn validate(&self) -> Result<(), OptionError> {
        check_range("every", self.every, 1, 1_000_000)?;
        check_range("until", self.until, self.from, u32::MAX)?;
        check_positive("grad_threshold", self.grad_threshold as f64)?;
        check_non_negative("abs_grad_threshold", self.abs_grad_threshold as f64)?;
        check_positive("split_scale", self.split_scale as f64)?;
        check_range("prune_opacity", self.prune_opacity, 0.0, 1.0)?;
        check_positive("prune_scale", self.prune_scale as f64)?;
        check_range("reset_opacity", self.reset_opacity, 1e-4, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_scaled() {
        let (p, f) = (TrainOptions::paper(), TrainOptions::fast());
        p.validate().unwrap();
        f.validate().unwrap();
        assert_eq!((p.iterations, f.iterations), (30_000, 3000));
        assert_eq!(f.densify.until, 1500);
        assert_eq!(f.loss.multiview_from, 700);
        // PGSR's scale rate for its own schedule, 3DGS's for the ten times shorter one.
        assert_eq!((p.lr.scale, f.lr.scale), (1e-3, 5e-3));
        assert_eq!(f.lr.rotation, p.lr.rotation);
        let q = TrainOptions::quick();
        q.validate().unwrap();
        let rounds: Vec<u32> = (1..q.iterations)
            .filter(|&i| q.refine_round_after(i))
            .collect();
        assert_eq!(rounds, [15, 45, 75]);
        let f_rounds = (1..f.iterations)
            .filter(|&i| f.refine_round_after(i))
            .count();
        assert_eq!(f_rounds, 5, "300, 600, 900, 1200, 1500");
        let no_pm = TrainOptions {
            loss: LossWeights {
                patchmatch: 0.0,
                ..f.loss.clone()
            },
            ..f.clone()
        };
        assert!(!(1..3000).any(|i| no_pm.refine_round_after(i)));
        assert_eq!(p.position_lr(0), 4e-5);
        assert!((p.position_lr(30_000) - 1.6e-6).abs() < 1e-12);
        let mid = p.position_lr(15_000);
        assert!((mid - (4e-5f32 * 1.6e-6).sqrt()).abs() < 1e-9, "{mid}");
        assert_eq!(
            (
                p.sh_degree_at(0),
                p.sh_degree_at(2500),
                p.sh_degree_at(9999)
            ),
            (0, 2, 3)
        );
    }

    #[test]
    fn nonsense_is_named() {
        for (bad, key) in [
            ("iterations=0", "iterations"),
            ("sh_degree=4", "sh_degree"),
            ("ncc_patch=8", "ncc_patch"),
            ("lr.scale=0", "lr.scale"),
            ("loss.dssim=2", "loss.dssim"),
            ("densify.until=10", "densify.until"),
            ("init=poisson", "init"),
        ] {
            let e = super::super::overrides::apply_strings(&TrainOptions::paper(), &[bad.into()])
                .and_then(|o: TrainOptions| o.validate().map(|_| ()))
                .unwrap_err();
            assert_eq!(e.key, key, "{bad}: {e}");
        }
    }
}
