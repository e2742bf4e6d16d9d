//! Plain Adam (Kingma & Ba) over the flat Gaussian records, one learning rate per record field.

use super::gaussians::{LOG_SCALE, MEAN, OPACITY, ROTATION, SH};

/// Learning rates per parameter group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningRates {
    pub mean: f32,
    pub rotation: f32,
    pub log_scale: f32,
    pub opacity: f32,
    /// DC colour term; higher SH terms use a twentieth of it (3DGS).
    pub sh: f32,
}

pub struct Adam {
    lr: Vec<f32>,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: i32,
}

/// The learning rate of each field of a record of `stride` floats.
pub fn lr_table(stride: usize, rates: LearningRates) -> Vec<f32> {
    let mut lr = vec![rates.sh / 20.0; stride];
    lr[MEAN..MEAN + 3].fill(rates.mean);
    lr[ROTATION..ROTATION + 4].fill(rates.rotation);
    lr[LOG_SCALE..LOG_SCALE + 3].fill(rates.log_scale);
    lr[OPACITY] = rates.opacity;
    lr[SH..SH + 3].fill(rates.sh);
    lr
}

impl Adam {
    pub fn new(stride: usize, len: usize, rates: LearningRates) -> Self {
        Self::with_table(lr_table(stride, rates), len)
    }

    /// Adam over `len` records with a learning rate per field (`lr.len()` is the stride).
    pub fn with_table(lr: Vec<f32>, len: usize) -> Self {
        let stride = lr.len();
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            // ARCHITECTURE.md, "Planar Gaussians" (3DGS): ε = 1e-15.
            eps: 1e-15,
            m: vec![0.0; stride * len],
            v: vec![0.0; stride * len],
            t: 0,
        }
    }

    /// One update of `params` with `grads` (same flat layout). Non-finite gradients are
    /// treated as zero so one bad splat cannot poison the moments.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grads.len(), self.m.len());
        self.t += 1;
        let c1 = 1.0 - self.beta1.powi(self.t);
        let c2 = 1.0 - self.beta2.powi(self.t);
        let stride = self.lr.len();
        for (i, p) in params.iter_mut().enumerate() {
            let g = if grads[i].is_finite() { grads[i] } else { 0.0 };
            self.m[i] = self.beta1 * self.m[i] + (1.0 - self.beta1) * g;
            self.v[i] = self.beta2 * self.v[i] + (1.0 - self.beta2) * g * g;
            let mh = self.m[i] / c1;
            let vh = self.v[i] / c2;
            *p -= self.lr[i % stride] * mh / (vh.sqrt() + self.eps);
        }
    }
}
