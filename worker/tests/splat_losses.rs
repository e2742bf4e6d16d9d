//! The loss kernels against their f64 CPU twins (whose gradients are checked against finite
//! differences in `splat::losses::reference`), on seeded random renders of an awkward size.

mod splat_scene;

use comvs_core::geometry::Pose;
use comvs_core::scene::{Intrinsics, ViewGeometry};
use comvs_core::testing::Rng;
use comvs_worker::splat::losses::reference;
use comvs_worker::splat::losses::{LossKernels, LossScratch, LossTargets, TermWeights};
use comvs_worker::splat::render::{OUT_STRIDE, channel};
use splat_scene::gpu;

fn camera(w: u32, h: u32) -> ViewGeometry {
    ViewGeometry {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: 30.0,
            fy: 31.0,
            cx: w as f64 * 0.47,
            cy: h as f64 * 0.52,
        },
        pose: Pose::from_quat_translation([1.0, 0.0, 0.0, 0.0], [0.0; 3]),
    }
}

fn assert_close(what: &str, got: &[f32], want: &[f64], rel: f64) {
    assert_eq!(got.len(), want.len(), "{what}");
    let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (*g as f64 - w).abs() <= rel * scale,
            "{what}[{i}]: GPU {g} vs CPU {w} (scale {scale})"
        );
    }
}

#[test]
fn image_terms_match_their_cpu_twins() {
    let gpu = gpu();
    let kernels = LossKernels::new(gpu).unwrap();
    let mut rng = Rng::new(31);
    for (w, h) in [(37u32, 29u32), (16, 16), (3, 3)] {
        let cam = camera(w, h);
        let pixels = (w * h) as usize;
        // A render: colours, normals near −z, a bumpy positive depth with a few holes.
        let mut image = vec![0.0f32; pixels * OUT_STRIDE];
        let mut render = vec![0.0f64; pixels * 3];
        let mut alpha = vec![0.0f64; pixels];
        let mut normal = vec![0.0f64; pixels * 3];
        let mut depth = vec![0.0f64; pixels];
        for p in 0..pixels {
            for c in 0..3 {
                let v = rng.f64() as f32;
                image[p * OUT_STRIDE + channel::RGB + c] = v;
                render[3 * p + c] = v as f64;
            }
            let a = rng.f64() as f32;
            image[p * OUT_STRIDE + channel::ALPHA] = a;
            alpha[p] = a as f64;
            let n = [0.4 * (rng.f64() - 0.5), 0.4 * (rng.f64() - 0.5), -1.0];
            for c in 0..3 {
                image[p * OUT_STRIDE + channel::NORMAL + c] = n[c] as f32;
                normal[3 * p + c] = n[c] as f32 as f64;
            }
            let d = if rng.f64() < 0.05 {
                0.0
            } else {
                (2.0 + 0.3 * ((p % w as usize) as f64 * 0.5).sin() + 0.1 * rng.f64()) as f32
            };
            image[p * OUT_STRIDE + channel::DEPTH] = d;
            depth[p] = d as f64;
        }
        let words: Vec<u32> = (0..pixels)
            .map(|_| (rng.next_u64() as u32) | 0xff00_0000)
            .collect();
        let target: Vec<f64> = words
            .iter()
            .flat_map(|&x| (0..3).map(move |c| ((x >> (8 * c)) & 255) as f64 / 255.0))
            .collect();
        let weights = reference::edge_weights(&target, w as usize, h as usize);
        let depth_target: Vec<f64> = (0..pixels)
            .map(|p| {
                if p % 5 == 0 {
                    0.0
                } else {
                    depth[p] + 0.2 * (rng.f64() - 0.5)
                }
            })
            .collect();
        let valid: Vec<bool> = depth_target.iter().map(|&t| t > 0.0).collect();
        let depth_target32: Vec<f32> = depth_target.iter().map(|&t| t as f32).collect();
        // The CPU twin reads the f32 target exactly as the GPU does.
        let depth_target: Vec<f64> = depth_target32.iter().map(|&t| t as f64).collect();

        let image_buf = gpu.upload("image", &image).unwrap();
        let grad_buf = gpu.storage::<f32>("grad", pixels * OUT_STRIDE).unwrap();
        let words_buf = gpu.upload("target", &words).unwrap();
        let weights32: Vec<f32> = weights.iter().map(|&v| v as f32).collect();
        let weights_buf = gpu.upload("edge weights", &weights32).unwrap();
        let depth_buf = gpu.upload("depth target", &depth_target32).unwrap();
        let n_valid = valid.iter().filter(|&&v| v).count();
        let mut scratch = LossScratch::new(gpu, pixels).unwrap();
        let bg = [0.3f32, 0.6, 0.9];
        let bg_buf = gpu.upload("background", &bg).unwrap();
        let bg64 = bg.map(|v| v as f64);
        let tw = TermWeights {
            dssim: 0.2,
            rgb: 1.0,
            depth: 1.0,
            depth_normal: 1.0,
            flatten: 0.0,
        };
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        kernels
            .record_image_terms(
                gpu,
                &mut enc,
                &cam,
                &image_buf,
                &grad_buf,
                &LossTargets {
                    rgb: &words_buf,
                    background: &bg_buf,
                    edge_weights: &weights_buf,
                    depth: Some((&depth_buf, n_valid)),
                },
                &tw,
                &mut scratch,
            )
            .unwrap();
        gpu.queue.submit([enc.finish()]);
        let grad = gpu.read_back(&grad_buf).unwrap();
        let g_bg_gpu = gpu.read_back(&scratch.background_grad).unwrap();
        let values = scratch.read_scalars(gpu).unwrap();

        let composited = reference::composite(&render, &alpha, bg64);
        let (_, g_c) = reference::rgb_loss(&composited, &target, w as usize, h as usize, 0.2);
        let (g_rgb, g_alpha, g_bg) = reference::composite_backward(&g_c, &alpha, bg64);
        let (l1, _) = reference::rgb_loss(&composited, &target, w as usize, h as usize, 0.0);
        let (ssim, _) = reference::rgb_loss(&composited, &target, w as usize, h as usize, 1.0);
        let (l_depth, g_depth) = reference::depth_loss(&depth, &depth_target, &valid);
        let (l_dn, g_dn_depth, g_dn_normal) =
            reference::depth_normal_loss(&depth, &normal, &weights, &cam);
        let pick =
            |c: usize| -> Vec<f32> { (0..pixels).map(|p| grad[p * OUT_STRIDE + c]).collect() };
        let rgb: Vec<f32> = (0..pixels)
            .flat_map(|p| (0..3).map(move |c| (p, c)))
            .map(|(p, c)| grad[p * OUT_STRIDE + channel::RGB + c])
            .collect();
        assert_close(&format!("{w}x{h} rgb grad"), &rgb, &g_rgb, 1e-4);
        assert_close(
            &format!("{w}x{h} alpha grad"),
            &pick(channel::ALPHA),
            &g_alpha,
            1e-4,
        );
        assert_close(
            &format!("{w}x{h} background grad"),
            &g_bg_gpu[..3],
            &g_bg,
            1e-4,
        );
        let want_depth: Vec<f64> = g_depth
            .iter()
            .zip(&g_dn_depth)
            .map(|(a, b)| a + b)
            .collect();
        assert_close(
            &format!("{w}x{h} depth grad"),
            &pick(channel::DEPTH),
            &want_depth,
            1e-3,
        );
        let nrm: Vec<f32> = (0..pixels)
            .flat_map(|p| (0..3).map(move |c| (p, c)))
            .map(|(p, c)| grad[p * OUT_STRIDE + channel::NORMAL + c])
            .collect();
        assert_close(&format!("{w}x{h} normal grad"), &nrm, &g_dn_normal, 1e-4);
        for (name, got, want) in [
            ("l1", values.l1, l1),
            ("1 - ssim", values.dssim, ssim),
            ("depth", values.depth, l_depth),
            ("depth-normal", values.depth_normal, l_dn),
        ] {
            assert!(
                (got - want).abs() <= 1e-4 * want.abs().max(1e-3),
                "{w}x{h} {name}: GPU {got} vs CPU {want}"
            );
        }
    }
}

#[test]
fn flattening_pulls_the_smallest_scale_of_visible_gaussians() {
    let gpu = gpu();
    let kernels = LossKernels::new(gpu).unwrap();
    let mut rng = Rng::new(5);
    let stride = 14usize;
    for n in [0usize, 1, 300] {
        let records: Vec<f32> = (0..n * stride)
            .map(|_| (rng.f64() * 4.0 - 3.0) as f32)
            .collect();
        let counts: Vec<u32> = (0..n).map(|i| (i % 3 != 0) as u32 * 2).collect();
        let grads0: Vec<f32> = (0..n * stride).map(|_| rng.f64() as f32).collect();
        let rec_buf = gpu.upload("records", &records).unwrap();
        let cnt_buf = gpu.upload("counts", &counts).unwrap();
        let grad_buf = gpu.upload("grads", &grads0).unwrap();
        let mut scratch = LossScratch::new(gpu, 1).unwrap();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        kernels
            .record_flatten(
                gpu,
                &mut enc,
                &camera(4, 4),
                &rec_buf,
                (n as u32, stride as u32),
                &cnt_buf,
                &grad_buf,
                100.0,
                &scratch,
            )
            .unwrap();
        gpu.queue.submit([enc.finish()]);
        let got = gpu.read_back(&grad_buf).unwrap();
        let visible = counts.iter().filter(|&&c| c > 0).count();
        let mut want = grads0.clone();
        let mut s_sum = 0.0f64;
        for i in 0..n {
            if counts[i] == 0 {
                continue;
            }
            let ls = &records[i * stride + 7..i * stride + 10];
            let mut k = 0;
            if ls[1] < ls[0] {
                k = 1;
            }
            if ls[2] < ls[k] {
                k = 2;
            }
            want[i * stride + 7 + k] += 100.0 * ls[k].exp() / visible as f32;
            s_sum += ls[k].exp() as f64;
        }
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
                "{n}: {i}: {g} vs {w}"
            );
        }
        let v = scratch.read_scalars(gpu).unwrap();
        if visible > 0 {
            let mean = s_sum / visible as f64;
            assert!(
                (v.flatten - mean).abs() <= 1e-5 * mean,
                "{} vs {mean}",
                v.flatten
            );
        }
    }
}

#[test]
fn multiview_terms_match_their_cpu_twins() {
    use comvs_worker::splat::losses::{MultiviewTerms, Sampling, SourceView};
    let gpu = gpu();
    let kernels = LossKernels::new(gpu).unwrap();
    let mut rng = Rng::new(41);
    let (w, h) = (29u32, 21u32);
    let reference_cam = camera(w, h);
    let mut source_cam = camera(w, h);
    let a: f64 = 0.05;
    source_cam.pose = Pose {
        rotation: [
            [a.cos(), 0.0, a.sin()],
            [0.0, 1.0, 0.0],
            [-a.sin(), 0.0, a.cos()],
        ],
        translation: [-0.2, 0.03, 0.01],
    };
    let pixels = (w * h) as usize;
    let smooth = |x: usize, y: usize, s: f64| {
        0.5 + 0.3 * (0.9 * x as f64 + s).sin() * (0.7 * y as f64 + 0.3).cos()
    };
    // Reference render: depth, normal, distance; source render: depth.
    let mut image = vec![0.0f32; pixels * OUT_STRIDE];
    let mut src_image = vec![0.0f32; pixels * OUT_STRIDE];
    let (mut d_ref, mut d_src) = (vec![0.0; pixels], vec![0.0; pixels]);
    let (mut normal, mut distance) = (vec![0.0; pixels * 3], vec![0.0; pixels]);
    for p in 0..pixels {
        let (x, y) = (p % w as usize, p / w as usize);
        let d = (2.0 + 0.2 * (x as f64 * 0.4).sin() + 0.05 * rng.f64()) as f32;
        image[p * OUT_STRIDE + channel::DEPTH] = d;
        d_ref[p] = d as f64;
        let ds = (2.0 + 0.2 * (y as f64 * 0.3).cos() + 0.05 * rng.f64()) as f32;
        src_image[p * OUT_STRIDE + channel::DEPTH] = ds;
        d_src[p] = ds as f64;
        let n = [0.05 * (rng.f64() - 0.5), 0.05 * (rng.f64() - 0.5), -1.0].map(|v| v as f32);
        for c in 0..3 {
            image[p * OUT_STRIDE + channel::NORMAL + c] = n[c];
            normal[3 * p + c] = n[c] as f64;
        }
        let dist = (2.5 + 0.1 * rng.f64()) as f32;
        image[p * OUT_STRIDE + channel::DISTANCE] = dist;
        distance[p] = dist as f64;
    }
    let grey = |s: f64| -> (Vec<u32>, Vec<f64>) {
        let words: Vec<u32> = (0..pixels)
            .map(|p| {
                let g = (smooth(p % w as usize, p / w as usize, s) * 255.0).round() as u32;
                g | (g << 8) | (g << 16) | 0xff00_0000
            })
            .collect();
        let rgb: Vec<f64> = words
            .iter()
            .flat_map(|&x| (0..3).map(move |c| ((x >> (8 * c)) & 255) as f64 / 255.0))
            .collect();
        (words, reference::luma(&rgb))
    };
    let (ref_words, grey_ref) = grey(0.0);
    let (src_words, grey_src) = grey(0.7);
    let sampling = Sampling::new(pixels, 300, 5);
    let sampled: Vec<bool> = (0..pixels).map(|p| sampling.contains(p)).collect();
    let samples = sampling.count(pixels);
    assert_eq!(samples, sampled.iter().filter(|&&s| s).count());
    let terms = MultiviewTerms {
        geometric: 1.0,
        photometric: 1.0,
        radius: 2,
        // Every evaluated pixel passes the photometric mask: random depths disagree a lot.
        max_error: 1e9,
        cap: 4.0,
        sampling,
    };
    let image_buf = gpu.upload("image", &image).unwrap();
    let src_buf = gpu.upload("source image", &src_image).unwrap();
    let ref_rgb = gpu.upload("ref rgb", &ref_words).unwrap();
    let src_rgb = gpu.upload("src rgb", &src_words).unwrap();
    let grad_buf = gpu.storage::<f32>("grad", pixels * OUT_STRIDE).unwrap();
    let mut scratch = LossScratch::new(gpu, pixels).unwrap();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    kernels
        .record_multiview(
            gpu,
            &mut enc,
            &reference_cam,
            &image_buf,
            &ref_rgb,
            &SourceView {
                geometry: &source_cam,
                image: &src_buf,
                rgb: &src_rgb,
            },
            &grad_buf,
            &terms,
            &scratch,
        )
        .unwrap();
    gpu.queue.submit([enc.finish()]);
    scratch.accumulated = 1;
    let grad = gpu.read_back(&grad_buf).unwrap();
    let values = scratch.read_scalars(gpu).unwrap();

    let (l_gc, g_depth, error) = reference::multiview_geometric(
        &d_ref,
        &d_src,
        &reference_cam,
        &source_cam,
        &sampled,
        samples,
        4.0,
    );
    let (l_pc, g_n, g_d) = reference::multiview_photometric(
        &grey_ref,
        &grey_src,
        &normal,
        &distance,
        &error,
        &reference_cam,
        &source_cam,
        2,
        1e9,
        samples,
    );
    assert!(error.iter().filter(|&&e| e >= 0.0).count() > 50);
    let pick = |c: usize| -> Vec<f32> { (0..pixels).map(|p| grad[p * OUT_STRIDE + c]).collect() };
    assert_close(
        "multiview depth grad",
        &pick(channel::DEPTH),
        &g_depth,
        1e-3,
    );
    assert_close(
        "multiview distance grad",
        &pick(channel::DISTANCE),
        &g_d,
        2e-3,
    );
    let nrm: Vec<f32> = (0..pixels)
        .flat_map(|p| (0..3).map(move |c| (p, c)))
        .map(|(p, c)| grad[p * OUT_STRIDE + channel::NORMAL + c])
        .collect();
    assert_close("multiview normal grad", &nrm, &g_n, 2e-3);
    for (name, got, want) in [
        ("geometric", values.multiview_geometric, l_gc),
        ("photometric", values.multiview_photometric, l_pc),
    ] {
        assert!(want > 0.0, "{name}: nothing evaluated");
        assert!(
            (got - want).abs() <= 1e-3 * want,
            "{name}: GPU {got} vs CPU {want}"
        );
    }
}
