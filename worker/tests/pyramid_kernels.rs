//! The grey and pyramid kernels against their CPU twins on seeded random images, awkward sizes
//! included, with output buffers poisoned beforehand so unwritten pixels fail.

use comvs_core::testing::Rng;
use comvs_worker::gpu::Gpu;
use comvs_worker::mvs::pyramid::{ImagePyramid, PyramidKernels, cpu, half_size, pack_rgba};

const POISON: f32 = f32::NAN;

fn gpu() -> &'static Gpu {
    Gpu::shared().expect("a GPU or lavapipe (apt-get install mesa-vulkan-drivers)")
}

fn assert_close(what: &str, gpu: &[f32], cpu: &[f32], tol: f32) {
    assert_eq!(gpu.len(), cpu.len(), "{what}: length");
    for (i, (g, c)) in gpu.iter().zip(cpu).enumerate() {
        assert!((g - c).abs() <= tol, "{what}: pixel {i}: gpu {g} cpu {c}");
    }
}

#[test]
fn grey_matches_cpu_on_awkward_sizes() {
    let gpu = gpu();
    let kernels = PyramidKernels::new(gpu).unwrap();
    let mut rng = Rng::new(7);
    // 1×1, one row/column, one past a workgroup (64), odd sizes, and one image needing more
    // than 65,535 workgroups of 64 (4.2 M pixels) so the folded 2-D launch is exercised.
    for (w, h) in [
        (1, 1),
        (1, 7),
        (65, 1),
        (17, 9),
        (64, 1),
        (255, 3),
        (2049, 2049),
    ] {
        let rgb = rng.bytes((w * h * 3) as usize);
        let rgba = gpu.upload("rgba", &pack_rgba(&rgb)).unwrap();
        let out = gpu.upload("grey", &vec![POISON; (w * h) as usize]).unwrap();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        kernels
            .grey
            .dispatch(gpu, &mut enc, (w, h), &rgba, &out)
            .unwrap();
        gpu.queue.submit([enc.finish()]);
        let got = gpu.read_back(&out).unwrap();
        assert_close(&format!("grey {w}x{h}"), &got, &cpu::grey(&rgb), 1e-6);
    }
}

#[test]
fn downsample_matches_cpu_on_awkward_sizes() {
    let gpu = gpu();
    let kernels = PyramidKernels::new(gpu).unwrap();
    let mut rng = Rng::new(11);
    for (w, h) in [
        (1, 1),
        (2, 1),
        (1, 5),
        (3, 3),
        (17, 9),
        (33, 65),
        (512, 384),
        (1001, 7),
    ] {
        let src: Vec<f32> = (0..w * h).map(|_| rng.f64() as f32).collect();
        let (ow, oh) = half_size(w, h);
        let src_buf = gpu.upload("src", &src).unwrap();
        let dst = gpu
            .upload("dst", &vec![POISON; (ow * oh) as usize])
            .unwrap();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        kernels
            .downsample
            .dispatch(gpu, &mut enc, (w, h), &src_buf, &dst)
            .unwrap();
        gpu.queue.submit([enc.finish()]);
        let got = gpu.read_back(&dst).unwrap();
        assert_close(
            &format!("downsample {w}x{h}"),
            &got,
            &cpu::downsample(&src, (w, h)),
            1e-6,
        );
    }
}

#[test]
fn downsample_preserves_constant_and_linear_images() {
    // A filter centred on (2x+1, 2y+1) keeps a linear ramp linear with half the slope.
    let (w, h) = (16u32, 12u32);
    let ramp: Vec<f32> = (0..w * h).map(|i| (i % w) as f32 + 0.5).collect();
    let half = cpu::downsample(&ramp, (w, h));
    for y in 0..h / 2 {
        for x in 1..w / 2 - 1 {
            let v = half[(y * w / 2 + x) as usize];
            assert!((v - (2 * x + 1) as f32).abs() < 1e-5, "({x},{y}) = {v}");
        }
    }
    let flat = cpu::downsample(&[0.25; 35], (7, 5));
    assert!(flat.iter().all(|&v| (v - 0.25).abs() < 1e-7));
}

#[test]
fn pyramid_of_a_real_view_matches_cpu() {
    let gpu = gpu();
    let kernels = PyramidKernels::new(gpu).unwrap();
    let capture = comvs_core::scene::Capture::open(comvs_core::testing::sample()).unwrap();
    let view = capture.load_view(3, 1600).unwrap();
    let size = (view.geometry.width, view.geometry.height);
    let pyramid = ImagePyramid::build(gpu, &kernels, &view.rgb, size, 3).unwrap();
    let expected = cpu::pyramid(&view.rgb, size, 3);
    assert_eq!(pyramid.sizes, vec![(256, 192), (128, 96), (64, 48)]);
    for (k, (buf, want)) in pyramid.levels.iter().zip(&expected).enumerate() {
        assert_close(
            &format!("level {k}"),
            &gpu.read_back(buf).unwrap(),
            want,
            1e-5,
        );
    }
}

#[test]
fn empty_image_is_an_error_not_a_dispatch() {
    let gpu = gpu();
    let kernels = PyramidKernels::new(gpu).unwrap();
    assert!(ImagePyramid::build(gpu, &kernels, &[], (0, 4), 2).is_err());
}

#[test]
fn invalid_wgsl_is_an_error_not_a_panic() {
    let gpu = gpu();
    let err = gpu
        .compute_pipeline_wgsl(
            "broken.wgsl",
            "@compute @workgroup_size(1) fn main() { let x: f32 = 1u; }",
            "main",
        )
        .unwrap_err();
    assert!(err.to_string().contains("broken.wgsl"), "{err}");
}
