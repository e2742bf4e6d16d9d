//! Grey-scale conversion and the image pyramid PatchMatch matches on (coarse-to-fine levels).
//!
//! Level 0 is the grey image at the view's resolution; level k+1 halves level k with a
//! [1 3 3 1]/8 filter centred so that intrinsics scale by exactly 1/2 per level. The whole
//! pyramid is built in one submission with no read-back.

use bytemuck::{Pod, Zeroable};

use crate::gpu::{Gpu, GpuBuffer, GpuError, Kernel};

/// Mirrors WGSL `ImageDims` (shaders/common/image.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq, Eq)]
pub struct ImageDims {
    pub width: u32,
    pub height: u32,
    pub src_width: u32,
    pub src_height: u32,
}
const _: () = assert!(std::mem::size_of::<ImageDims>() == 16);

/// Size of the next-coarser level.
pub fn half_size(width: u32, height: u32) -> (u32, u32) {
    ((width / 2).max(1), (height / 2).max(1))
}

/// Packs RGB8 pixels into the little-endian RGBA8 words `grey.wgsl` reads.
pub fn pack_rgba(rgb: &[u8]) -> Vec<u32> {
    rgb.chunks_exact(3)
        .map(|p| u32::from_le_bytes([p[0], p[1], p[2], 255]))
        .collect()
}

/// `shaders/grey.wgsl`: RGBA8 words to grey in [0, 1].
pub struct GreyKernel {
    kernel: Kernel,
}

impl GreyKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "grey.wgsl")?,
        })
    }

    pub fn dispatch(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        (width, height): (u32, u32),
        rgba: &GpuBuffer<u32>,
        grey: &GpuBuffer<f32>,
    ) -> Result<(), GpuError> {
        let dims = gpu.uniform(
            "grey dims",
            &ImageDims {
                width,
                height,
                src_width: width,
                src_height: height,
            },
        );
        self.kernel.record_linear(
            gpu,
            encoder,
            width * height,
            &[dims.as_entire_binding(), rgba.binding(), grey.binding()],
        )
    }
}

/// `shaders/pyramid_downsample.wgsl`.
pub struct DownsampleKernel {
    kernel: Kernel,
}

impl DownsampleKernel {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            kernel: Kernel::new(gpu, "pyramid_downsample.wgsl")?,
        })
    }

    /// Writes the half-size image of `src` (`src_size`) into `dst`.
    pub fn dispatch(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        src_size: (u32, u32),
        src: &GpuBuffer<f32>,
        dst: &GpuBuffer<f32>,
    ) -> Result<(), GpuError> {
        let (width, height) = half_size(src_size.0, src_size.1);
        let dims = gpu.uniform(
            "downsample dims",
            &ImageDims {
                width,
                height,
                src_width: src_size.0,
                src_height: src_size.1,
            },
        );
        self.kernel.record_image(
            gpu,
            encoder,
            (width, height),
            &[dims.as_entire_binding(), src.binding(), dst.binding()],
        )
    }
}

/// The kernels a pyramid needs, compiled once and reused for every view.
pub struct PyramidKernels {
    pub grey: GreyKernel,
    pub downsample: DownsampleKernel,
}

impl PyramidKernels {
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        Ok(Self {
            grey: GreyKernel::new(gpu)?,
            downsample: DownsampleKernel::new(gpu)?,
        })
    }
}

/// Grey levels of one view on the GPU, finest first.
pub struct ImagePyramid {
    pub sizes: Vec<(u32, u32)>,
    pub levels: Vec<GpuBuffer<f32>>,
}

impl ImagePyramid {
    /// Uploads RGB8 pixels and builds `levels` grey levels (at least 1) in one submission.
    pub fn build(
        gpu: &Gpu,
        kernels: &PyramidKernels,
        rgb: &[u8],
        (width, height): (u32, u32),
        levels: usize,
    ) -> Result<ImagePyramid, GpuError> {
        assert_eq!(rgb.len(), (width * height * 3) as usize, "RGB buffer size");
        if width == 0 || height == 0 {
            return Err(GpuError::TooLarge {
                what: "image".into(),
                message: format!("{width}x{height} has no pixels"),
            });
        }
        let rgba = gpu.upload("rgba", &pack_rgba(rgb))?;
        let mut sizes = vec![(width, height)];
        let mut bufs = vec![gpu.storage::<f32>("grey level 0", (width * height) as usize)?];
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        kernels
            .grey
            .dispatch(gpu, &mut encoder, (width, height), &rgba, &bufs[0])?;
        for k in 1..levels.max(1) {
            let src = sizes[k - 1];
            let dst = half_size(src.0, src.1);
            let buf = gpu.storage::<f32>(&format!("grey level {k}"), (dst.0 * dst.1) as usize)?;
            kernels
                .downsample
                .dispatch(gpu, &mut encoder, src, &bufs[k - 1], &buf)?;
            sizes.push(dst);
            bufs.push(buf);
        }
        gpu.queue.submit([encoder.finish()]);
        Ok(ImagePyramid {
            sizes,
            levels: bufs,
        })
    }
}

/// CPU twins of the kernels, with the same arithmetic in f32 and the same summation order.
pub mod cpu {
    use super::half_size;

    pub fn grey(rgb: &[u8]) -> Vec<f32> {
        rgb.chunks_exact(3)
            .map(|p| {
                let [r, g, b] = [p[0], p[1], p[2]].map(|c| c as f32 / 255.0);
                0.299 * r + 0.587 * g + 0.114 * b
            })
            .collect()
    }

    pub fn downsample(src: &[f32], (w, h): (u32, u32)) -> Vec<f32> {
        let (ow, oh) = half_size(w, h);
        let tap = |k: i32| if k == 0 || k == 3 { 0.125f32 } else { 0.375 };
        let at = |x: i32, y: i32| {
            src[(y.clamp(0, h as i32 - 1) as u32 * w + x.clamp(0, w as i32 - 1) as u32) as usize]
        };
        let mut out = Vec::with_capacity((ow * oh) as usize);
        for oy in 0..oh as i32 {
            for ox in 0..ow as i32 {
                let (x0, y0) = (2 * ox - 1, 2 * oy - 1);
                let mut acc = 0.0f32;
                for j in 0..4 {
                    let mut row = 0.0f32;
                    for i in 0..4 {
                        row += tap(i) * at(x0 + i, y0 + j);
                    }
                    acc += tap(j) * row;
                }
                out.push(acc);
            }
        }
        out
    }

    /// All levels, finest first.
    pub fn pyramid(rgb: &[u8], size: (u32, u32), levels: usize) -> Vec<Vec<f32>> {
        let mut out = vec![grey(rgb)];
        let mut s = size;
        for _ in 1..levels.max(1) {
            let next = downsample(out.last().unwrap(), s);
            s = half_size(s.0, s.1);
            out.push(next);
        }
        out
    }
}
