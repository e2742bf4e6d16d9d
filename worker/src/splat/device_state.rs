//! The trainer's state on the device: the Gaussians, the backward pass's pooled buffers,
//! Adam's moments and densification's statistics; uploaded from and downloaded to the host
//! at densification steps, opacity resets, checkpoints and the end.

use super::densify::{HostState, STATS_PER_SPLAT};
use super::gaussians::GpuGaussians;
use super::optimizer::GpuAdam;
use super::render::BackwardBuffers;
use crate::gpu::{Gpu, GpuBuffer, GpuError};

/// The Gaussians and their optimiser state on the device.
pub(super) struct DeviceState {
    pub(super) gaussians: GpuGaussians,
    pub(super) backward: BackwardBuffers,
    pub(super) adam: GpuAdam,
    pub(super) stats: GpuBuffer<f32>,
}

impl DeviceState {
    /// `stats`: densification's statistics to carry on with (a resume, an opacity reset);
    /// `None` starts them from zero (a fresh run, after a densification).
    pub(super) fn upload(
        gpu: &Gpu,
        host: &HostState,
        sh_degree: u32,
        adam_step: u32,
        stats: Option<&[f32]>,
    ) -> Result<Self, GpuError> {
        let n = host.len();
        let floats = host.params.len();
        let mut adam = GpuAdam::new(gpu, floats, host.stride, 1e-15)?;
        gpu.queue
            .write_buffer(&adam.m.buffer, 0, bytemuck::cast_slice(&host.m));
        gpu.queue
            .write_buffer(&adam.v.buffer, 0, bytemuck::cast_slice(&host.v));
        adam.step = adam_step;
        let stats_buffer = gpu.storage("densify stats", STATS_PER_SPLAT * n)?;
        if let Some(s) = stats.filter(|s| s.len() == STATS_PER_SPLAT * n) {
            gpu.queue
                .write_buffer(&stats_buffer.buffer, 0, bytemuck::cast_slice(s));
        }
        Ok(Self {
            gaussians: GpuGaussians {
                buffer: gpu.upload_large("train gaussians", &host.params)?,
                len: n as u32,
                sh_degree,
            },
            backward: BackwardBuffers::new(gpu, n, floats)?,
            adam,
            stats: stats_buffer,
        })
    }

    pub(super) fn download(
        &self,
        gpu: &Gpu,
        stride: usize,
    ) -> Result<(HostState, Vec<f32>), GpuError> {
        Ok((
            HostState {
                stride,
                params: gpu.read_back(&self.gaussians.buffer)?,
                m: gpu.read_back(&self.adam.m)?,
                v: gpu.read_back(&self.adam.v)?,
            },
            gpu.read_back(&self.stats)?,
        ))
    }

    pub(super) fn bytes(&self) -> u64 {
        self.gaussians.buffer.size_bytes()
            + self.backward.grads.size_bytes()
            + self.backward.grad_projected.size_bytes()
            + self.adam.m.size_bytes()
            + self.adam.v.size_bytes()
            + self.stats.size_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::gaussians::stride;

    /// The statistics a resumed run (or an opacity reset) hands over reach the device intact;
    /// without them they start from zero.
    #[test]
    fn device_state_keeps_the_densification_statistics_it_is_given() {
        let gpu = Gpu::shared().expect("a GPU or lavapipe (apt-get install mesa-vulkan-drivers)");
        let stride = stride(0);
        let n = 7;
        let host = HostState {
            stride,
            params: vec![0.5; n * stride],
            m: vec![0.0; n * stride],
            v: vec![0.0; n * stride],
        };
        let stats: Vec<f32> = (0..STATS_PER_SPLAT * n).map(|i| i as f32 * 0.5).collect();
        let state = DeviceState::upload(gpu, &host, 0, 3, Some(&stats)).unwrap();
        assert_eq!(state.download(gpu, stride).unwrap().1, stats);
        let fresh = DeviceState::upload(gpu, &host, 0, 3, None).unwrap();
        assert!(
            fresh
                .download(gpu, stride)
                .unwrap()
                .1
                .iter()
                .all(|s| *s == 0.0)
        );
    }
}
