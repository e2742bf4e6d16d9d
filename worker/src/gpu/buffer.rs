//! Typed storage buffers: upload, allocate, poison, read back.

use std::marker::PhantomData;

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use super::{Gpu, GpuError};

/// A GPU buffer holding `len` values of `T`.
pub struct GpuBuffer<T: Pod> {
    pub buffer: wgpu::Buffer,
    pub len: usize,
    _t: PhantomData<T>,
}

impl<T: Pod> GpuBuffer<T> {
    pub fn binding(&self) -> wgpu::BindingResource<'_> {
        self.buffer.as_entire_binding()
    }

    pub fn size_bytes(&self) -> u64 {
        (self.len * std::mem::size_of::<T>()) as u64
    }
}

const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

impl Gpu {
    /// A storage buffer initialised with `data`. Empty data still gets a (4-byte) buffer,
    /// because zero-sized bindings are invalid.
    pub fn upload<T: Pod>(&self, label: &str, data: &[T]) -> Result<GpuBuffer<T>, GpuError> {
        self.check_size(label, std::mem::size_of_val(data) as u64)?;
        Ok(self.upload_unchecked(label, data))
    }

    /// [`Gpu::upload`] of a buffer that is only ever bound in windows within the binding
    /// limit (`splat::window`): limited by the device's buffer size instead.
    pub fn upload_large<T: Pod>(&self, label: &str, data: &[T]) -> Result<GpuBuffer<T>, GpuError> {
        self.check_buffer_size(label, std::mem::size_of_val(data) as u64)?;
        Ok(self.upload_unchecked(label, data))
    }

    fn upload_unchecked<T: Pod>(&self, label: &str, data: &[T]) -> GpuBuffer<T> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let padded;
        let contents = if bytes.len() < 4 {
            padded = [bytes, &[0u8; 4][bytes.len()..]].concat();
            &padded[..]
        } else {
            bytes
        };
        let buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: STORAGE,
            });
        GpuBuffer {
            buffer,
            len: data.len(),
            _t: PhantomData,
        }
    }

    /// A zero-filled storage buffer of `len` values.
    pub fn storage<T: Pod>(&self, label: &str, len: usize) -> Result<GpuBuffer<T>, GpuError> {
        let size = (len * std::mem::size_of::<T>()) as u64;
        self.check_size(label, size)?;
        Ok(self.storage_unchecked(label, len))
    }

    /// [`Gpu::storage`] of a buffer that is only ever bound in windows within the binding
    /// limit (`splat::window`): limited by the device's buffer size instead.
    pub fn storage_large<T: Pod>(&self, label: &str, len: usize) -> Result<GpuBuffer<T>, GpuError> {
        self.check_buffer_size(label, (len * std::mem::size_of::<T>()) as u64)?;
        Ok(self.storage_unchecked(label, len))
    }

    fn storage_unchecked<T: Pod>(&self, label: &str, len: usize) -> GpuBuffer<T> {
        let size = (len * std::mem::size_of::<T>()) as u64;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(4).next_multiple_of(4),
            usage: STORAGE,
            mapped_at_creation: false,
        });
        GpuBuffer {
            buffer,
            len,
            _t: PhantomData,
        }
    }

    /// A uniform buffer holding one `T`.
    pub fn uniform<T: Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::bytes_of(value),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
    }

    /// Reads a buffer back to the CPU. This is a full stall: it submits, waits for the queue to
    /// drain and maps a staging copy. Use it for results and tests, never inside a kernel chain.
    pub fn read_back<T: Pod>(&self, buf: &GpuBuffer<T>) -> Result<Vec<T>, GpuError> {
        let size = buf.size_bytes();
        if size == 0 {
            return Ok(Vec::new());
        }
        self.read_backs
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read_back staging"),
            size: size.next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(&buf.buffer, 0, &staging, 0, size.next_multiple_of(4));
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let view = staging
            .get_mapped_range(..)
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let out = bytemuck::cast_slice::<u8, T>(&view[..size as usize]).to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    /// How many read-backs (full stalls) this device has done: what tests of a loop's sync
    /// points count.
    pub fn read_backs(&self) -> u64 {
        self.read_backs.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn check_buffer_size(&self, label: &str, size: u64) -> Result<(), GpuError> {
        let max = self.limits.max_buffer_size;
        if size > max {
            return Err(GpuError::TooLarge {
                what: label.into(),
                message: format!("{size} bytes, the device's buffers hold at most {max}"),
            });
        }
        Ok(())
    }

    fn check_size(&self, label: &str, size: u64) -> Result<(), GpuError> {
        let max = self.limits.max_storage_buffer_binding_size;
        if size > max {
            return Err(GpuError::TooLarge {
                what: label.into(),
                message: format!("{size} bytes, the device binds at most {max}"),
            });
        }
        Ok(())
    }
}
