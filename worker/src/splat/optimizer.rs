//! Adam on the GPU (`shaders/splat_adam.wgsl`) over the flat Gaussian records, with a learning
//! rate per record field; its CPU twin is [`super::adam::Adam`]. The moments live on the
//! device beside the parameters, sized for a capacity so densification can grow the set.

use bytemuck::{Pod, Zeroable};

use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};
use crate::splat::window::record_windows;

/// Mirrors WGSL `AdamParams` (shaders/splat_adam.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct AdamParams {
    pub n: u32,
    pub stride: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub bias1: f32,
    pub bias2: f32,
    pub _pad2: f32,
    pub _pad3: f32,
    pub _pad4: f32,
}
const _: () = assert!(std::mem::size_of::<AdamParams>() == 48);

pub struct GpuAdam {
    kernel: Kernel,
    lr: GpuBuffer<f32>,
    pub m: GpuBuffer<f32>,
    pub v: GpuBuffer<f32>,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// Steps taken (t of the bias corrections).
    pub step: u32,
    stride: usize,
}

impl GpuAdam {
    /// Zero moments for `capacity` floats of records of `stride` floats.
    pub fn new(gpu: &Gpu, capacity: usize, stride: usize, eps: f32) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "splat_adam.wgsl")?,
            lr: gpu.storage("adam lr", stride)?,
            m: gpu.storage_large("adam m", capacity)?,
            v: gpu.storage_large("adam v", capacity)?,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            step: 0,
            stride,
        })
    }

    /// The learning rate of each record field (`stride` values), from now on.
    pub fn set_learning_rates(&self, gpu: &Gpu, lr: &[f32]) {
        assert_eq!(lr.len(), self.stride, "one learning rate per record field");
        gpu.queue
            .write_buffer(&self.lr.buffer, 0, bytemuck::cast_slice(lr));
    }

    /// Records one step over the first `floats` values of `values` with `grads`.
    pub fn record_step(
        &mut self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        values: &GpuBuffer<f32>,
        grads: &GpuBuffer<f32>,
        floats: usize,
    ) -> Result<(), GpuError> {
        assert!(floats <= self.m.len && floats <= values.len && floats <= grads.len);
        self.step += 1;
        let t = self.step as i32;
        let params = AdamParams {
            n: floats as u32,
            stride: self.stride as u32,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            bias1: 1.0 - self.beta1.powi(t),
            bias2: 1.0 - self.beta2.powi(t),
            ..Zeroable::zeroed()
        };
        // One dispatch per window of whole records (splat::window), so the record buffers
        // are never bound whole; a window starts on a record, so lr[i % stride] holds.
        assert_eq!(floats % self.stride, 0, "a step covers whole records");
        let records = (floats / self.stride) as u32;
        for window in record_windows(gpu, records, self.stride) {
            let uniform = gpu.uniform(
                "adam params",
                &AdamParams {
                    n: window.count * self.stride as u32,
                    ..params
                },
            );
            self.kernel.record_linear(
                gpu,
                encoder,
                window.count * self.stride as u32,
                &[
                    uniform.as_entire_binding(),
                    self.lr.binding(),
                    window.bind(grads, self.stride),
                    window.bind(values, self.stride),
                    window.bind(&self.m, self.stride),
                    window.bind(&self.v, self.stride),
                ],
            )?;
        }
        Ok(())
    }
}
