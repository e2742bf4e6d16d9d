//! Windows over the Gaussian record buffers, so that a splat state larger than the device's
//! storage-binding limit still renders and trains (1 M Gaussians with SH degree 3 are 236 MB
//! of parameters, and as much again for the gradients and each Adam moment, against
//! lavapipe's 128 MiB binding).
//!
//! The record buffers (parameters, their gradients, Adam's moments) are allocated up to the
//! device's buffer-size limit ([`Gpu::storage_large`]) and never bound whole: every
//! per-Gaussian kernel (`splat_project`, `splat_project_backward`, `loss_flatten*`,
//! `splat_adam`) is dispatched once per window, with the records of that window bound from its
//! first record on and a [`RecordWindow`] uniform saying which Gaussians those are. The
//! per-Gaussian outputs (projected records, tile counts, sort keys) are small enough to stay
//! whole and are indexed by the global Gaussian id. A state within the limit has one window,
//! and the kernels then do exactly what they did before windows existed.

use bytemuck::{Pod, Zeroable};

use crate::gpu::{Gpu, GpuBuffer};

/// Mirrors WGSL `RecordWindow` (shaders/common/window.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct RecordWindow {
    /// Global id of the window's first Gaussian.
    pub first: u32,
    /// Gaussians in the window.
    pub count: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}
const _: () = assert!(std::mem::size_of::<RecordWindow>() == 16);

/// Windows start at a multiple of this many records: 64 records of any number of f32 are a
/// multiple of 256 bytes, WebGPU's largest storage offset alignment.
const RECORD_ALIGN: u64 = 64;

impl RecordWindow {
    /// Byte range of the window in a buffer of `stride`-float records.
    pub fn range(&self, stride: usize) -> (u64, u64) {
        let record = stride as u64 * 4;
        (self.first as u64 * record, self.count as u64 * record)
    }

    /// The window of `buf` (records of `stride` floats) as a binding.
    pub fn bind<'a>(&self, buf: &'a GpuBuffer<f32>, stride: usize) -> wgpu::BindingResource<'a> {
        let (offset, size) = self.range(stride);
        debug_assert!(offset + size <= buf.size_bytes(), "window past the buffer");
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &buf.buffer,
            offset,
            size: std::num::NonZeroU64::new(size),
        })
    }

    /// The window's uniform.
    pub fn uniform(&self, gpu: &Gpu) -> wgpu::Buffer {
        gpu.uniform("record window", self)
    }
}

/// Records per window on `gpu` for records of `stride` floats: as many as one binding holds,
/// rounded down to [`RECORD_ALIGN`].
pub fn records_per_window(gpu: &Gpu, stride: usize) -> u32 {
    let limit = gpu.limits.max_storage_buffer_binding_size;
    let per = (limit / (stride as u64 * 4)) / RECORD_ALIGN * RECORD_ALIGN;
    per.clamp(RECORD_ALIGN, u32::MAX as u64) as u32
}

/// The windows covering `n` records of `stride` floats (none for `n` = 0).
pub fn record_windows(gpu: &Gpu, n: u32, stride: usize) -> Vec<RecordWindow> {
    windows(n, records_per_window(gpu, stride))
}

fn windows(n: u32, per: u32) -> Vec<RecordWindow> {
    (0..n.div_ceil(per))
        .map(|w| {
            let first = w * per;
            RecordWindow {
                first,
                count: per.min(n - first),
                ..Zeroable::zeroed()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_tile_the_records_exactly() {
        for (n, per) in [
            (0, 64),
            (1, 64),
            (64, 64),
            (65, 64),
            (1000, 128),
            (1_000_000, 142_144),
        ] {
            let w = windows(n, per);
            assert_eq!(w.iter().map(|w| w.count).sum::<u32>(), n, "{n} / {per}");
            let mut next = 0;
            for x in &w {
                assert_eq!(x.first, next);
                assert!(x.count > 0 && x.count <= per);
                assert_eq!(x.first % per, 0);
                next += x.count;
            }
        }
    }

    #[test]
    fn windows_fit_the_binding_limit_and_stay_aligned() {
        // 1 M Gaussians with SH degree 3 (59 floats) under lavapipe's 128 MiB.
        let limit: u64 = 128 << 20;
        let stride = 59usize;
        let per = ((limit / (stride as u64 * 4)) / RECORD_ALIGN * RECORD_ALIGN) as u32;
        let w = windows(1_000_000, per);
        assert_eq!(w.len(), 2);
        for x in &w {
            let (offset, size) = x.range(stride);
            assert!(size <= limit);
            assert_eq!(offset % 256, 0);
        }
    }
}
