//! Backward pass: GPU gradients of every parameter group against central finite differences
//! of the CPU f64 reference, for upstream gradients on each output (colour + alpha, normal,
//! distance, unbiased depth, expected depth); both float-accumulation schemes agree; NaN
//! splats get zero gradients and leave the others' unchanged.
//!
//! The scenes render with the smooth alpha cut-off (no step at τ, no early termination), so
//! the reference is continuous and finite differences are meaningful.

mod splat_scene;

use comvs_core::scene::ViewGeometry;
use comvs_core::testing::Rng;
use comvs_worker::splat::gaussians::{LOG_SCALE, MEAN, OPACITY, ROTATION, SH};
use comvs_worker::splat::reference;
use comvs_worker::splat::render::{OUT_STRIDE, channel};
use comvs_worker::splat::{Accumulation, Gaussians, Rasterizer, RenderOptions};
use splat_scene::{camera, gpu, scene, to_f64, uniform};

fn options() -> RenderOptions {
    RenderOptions {
        background: [0.3, 0.6, 0.1],
        smooth_cutoff: true,
        ..Default::default()
    }
}

/// Random upstream gradients on `channels`; depth only where the reference pixel is well
/// covered (a depth loss is masked like that: D/(−N·r) is ill-conditioned at the fringes).
fn upstream(rng: &mut Rng, want: &[f64], channels: &[usize]) -> Vec<f32> {
    let mut g = vec![0.0f32; want.len()];
    for p in 0..want.len() / OUT_STRIDE {
        for &ch in channels {
            if ch == channel::DEPTH && want[p * OUT_STRIDE + channel::ALPHA] < 0.3 {
                continue;
            }
            g[p * OUT_STRIDE + ch] = uniform(rng, -1.0, 1.0) as f32;
        }
    }
    g
}

/// The largest magnitude in `v` (the scale gradient tolerances are relative to).
fn largest(v: &[f32]) -> f32 {
    v.iter().fold(0f32, |m, x| m.max(x.abs()))
}

/// The largest |a_i − b_i|.
fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max)
}

fn loss(data: &[f64], deg: u32, cam: &ViewGeometry, up: &[f32], opts: &RenderOptions) -> f64 {
    let out = reference::render(data, deg, cam, opts);
    out.iter().zip(up).map(|(o, g)| o * *g as f64).sum()
}

fn gpu_grads(
    r: &Rasterizer,
    g: &Gaussians,
    cam: &ViewGeometry,
    up: &[f32],
    acc: Accumulation,
) -> Vec<f32> {
    gpu_grads_with(r, g, cam, up, acc, &options())
}

fn gpu_grads_with(
    r: &Rasterizer,
    g: &Gaussians,
    cam: &ViewGeometry,
    up: &[f32],
    acc: Accumulation,
    opts: &RenderOptions,
) -> Vec<f32> {
    let gpu = gpu();
    let gg = g.upload(gpu).unwrap();
    let frame = r.forward(gpu, &gg, cam, opts).unwrap();
    let up = gpu.upload("upstream", up).unwrap();
    let grads = r.backward(gpu, &gg, &frame, &up, acc).unwrap();
    gpu.read_back(&grads).unwrap()
}

const GROUPS: [(&str, usize, usize); 6] = [
    ("mean", MEAN, MEAN + 3),
    ("rotation", ROTATION, ROTATION + 4),
    ("log_scale", LOG_SCALE, LOG_SCALE + 3),
    ("opacity", OPACITY, OPACITY + 1),
    ("sh dc", SH, SH + 3),
    ("sh rest", SH + 3, usize::MAX),
];

/// Compares every parameter of every group: |gpu − fd| ≤ 2e-3 · max|fd| of the group + 1e-6
/// (measured: ≤ 2.6e-4 for the colour test's means, ≤ 2.1e-5 for every other group; f32 GPU
/// against f64 central differences with h = 1e-5).
fn check_against_fd(what: &str, g: &Gaussians, cam: &ViewGeometry, up: &[f32], got: &[f32]) {
    check_against_fd_with(what, g, cam, up, got, &options());
}

/// Central differences of the reference under `opts`. With the default step cut-off a
/// perturbation can flip a contribution across τ or the transmittance bound: there the loss
/// jumps and no gradient exists. Such coordinates (the forward and backward one-sided
/// differences disagree by more than 5 % of the group's scale) are left out, and at most 10 %
/// of a group may be.
fn check_against_fd_with(
    what: &str,
    g: &Gaussians,
    cam: &ViewGeometry,
    up: &[f32],
    got: &[f32],
    opts: &RenderOptions,
) {
    let deg = g.sh_degree;
    let stride = g.stride();
    let base = to_f64(g);
    let h = 1e-5;
    let l0 = loss(&base, deg, cam, up, opts);
    let mut fd = vec![0.0f64; base.len()];
    let mut one_sided = vec![(0.0f64, 0.0f64); base.len()];
    for (i, f) in fd.iter_mut().enumerate() {
        let mut x = base.clone();
        x[i] = base[i] + h;
        let lp = loss(&x, deg, cam, up, opts);
        x[i] = base[i] - h;
        let lm = loss(&x, deg, cam, up, opts);
        *f = (lp - lm) / (2.0 * h);
        one_sided[i] = ((lp - l0) / h, (l0 - lm) / h);
    }
    for (name, lo, hi) in GROUPS {
        let hi = hi.min(stride);
        if lo >= hi {
            continue;
        }
        let idx: Vec<usize> = (0..g.len())
            .flat_map(|s| (lo..hi).map(move |c| s * stride + c))
            .collect();
        let scale = idx.iter().map(|&i| fd[i].abs()).fold(0.0, f64::max);
        let kink = |i: usize| (one_sided[i].0 - one_sided[i].1).abs() > 0.05 * scale.max(1e-12);
        let skipped = idx.iter().filter(|&&i| kink(i)).count();
        assert!(
            skipped * 10 <= idx.len(),
            "{what}: {name}: {skipped} of {} coordinates at a discontinuity",
            idx.len()
        );
        let mut worst: f64 = 0.0;
        for &i in idx.iter().filter(|&&i| !kink(i)) {
            let e = (got[i] as f64 - fd[i]).abs();
            worst = worst.max(e / scale.max(1e-12));
            assert!(
                e <= 2e-3 * scale + 1e-6,
                "{what}: {name} of splat {} field {}: gpu {} fd {} (group max {scale})",
                i / stride,
                i % stride,
                got[i],
                fd[i]
            );
        }
        eprintln!("{what}: {name}: max |fd| {scale:.3e}, worst relative error {worst:.2e}");
    }
}

fn check_channels(seed: u64, channels: &[usize], what: &str) {
    let mut r = Rasterizer::new(gpu()).unwrap();
    r.poison = Some(f32::NAN.to_bits());
    let cam = camera();
    let mut rng = Rng::new(seed);
    let g = scene(&mut rng, &cam, 10, 3);
    let want = reference::render(&to_f64(&g), 3, &cam, &options());
    let up = upstream(&mut rng, &want, channels);
    let got = gpu_grads(&r, &g, &cam, &up, Accumulation::CompareExchange);
    check_against_fd(what, &g, &cam, &up, &got);
}

#[test]
fn gradients_through_colour_and_alpha_match_finite_differences() {
    check_channels(11, &[0, 1, 2, channel::ALPHA], "colour + alpha");
}

#[test]
fn gradients_through_normal_match_finite_differences() {
    check_channels(12, &[4, 5, 6], "normal");
}

#[test]
fn gradients_through_distance_match_finite_differences() {
    check_channels(13, &[channel::DISTANCE], "distance");
}

#[test]
fn gradients_through_unbiased_depth_match_finite_differences() {
    check_channels(14, &[channel::DEPTH], "depth");
}

#[test]
fn gradients_through_expected_depth_match_finite_differences() {
    check_channels(15, &[channel::EXPECTED_DEPTH], "expected depth");
}

#[test]
fn gradients_through_every_output_match_finite_differences() {
    check_channels(
        16,
        &(0..=channel::EXPECTED_DEPTH).collect::<Vec<_>>(),
        "all outputs",
    );
}

/// The default 3DGS cut-off (a step at τ = 1/255 and early termination), the path training
/// takes, against central differences of the reference under the same options.
#[test]
fn gradients_with_the_default_step_cutoff_match_finite_differences() {
    let opts = RenderOptions {
        background: [0.3, 0.6, 0.1],
        ..Default::default()
    };
    assert!(!opts.smooth_cutoff);
    let r = Rasterizer::new(gpu()).unwrap();
    let cam = camera();
    let mut rng = Rng::new(23);
    let g = scene(&mut rng, &cam, 10, 1);
    let want = reference::render(&to_f64(&g), 1, &cam, &opts);
    let channels: Vec<usize> = (0..=channel::EXPECTED_DEPTH).collect();
    let up = upstream(&mut rng, &want, &channels);
    let got = gpu_grads_with(&r, &g, &cam, &up, Accumulation::CompareExchange, &opts);
    check_against_fd_with("step cut-off", &g, &cam, &up, &got, &opts);
}

#[test]
fn accumulation_schemes_agree() {
    let r = Rasterizer::new(gpu()).unwrap();
    if r.best_accumulation() != Accumulation::NativeAtomic {
        // Nothing to compare on such an adapter; what it must do is refuse the native path
        // with the reason rather than fall back silently.
        let gpu = gpu();
        let cam = camera();
        let g = scene(&mut Rng::new(1), &cam, 3, 0);
        let gg = g.upload(gpu).unwrap();
        let frame = r.forward(gpu, &gg, &cam, &options()).unwrap();
        let up = gpu
            .storage::<f32>("upstream", cam.pixels() * OUT_STRIDE)
            .unwrap();
        let e = r
            .backward(gpu, &gg, &frame, &up, Accumulation::NativeAtomic)
            .err()
            .expect("the native path is refused without SHADER_FLOAT32_ATOMIC");
        assert!(e.to_string().contains("SHADER_FLOAT32_ATOMIC"), "{e}");
        return;
    }
    let cam = camera();
    let mut rng = Rng::new(17);
    let g = scene(&mut rng, &cam, 200, 2);
    let want = reference::render(&to_f64(&g), 2, &cam, &options());
    let up = upstream(
        &mut rng,
        &want,
        &(0..=channel::EXPECTED_DEPTH).collect::<Vec<_>>(),
    );
    let a = gpu_grads(&r, &g, &cam, &up, Accumulation::CompareExchange);
    let b = gpu_grads(&r, &g, &cam, &up, Accumulation::NativeAtomic);
    let scale = largest(&a);
    assert!(scale > 0.0);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        // Same terms, different summation order.
        assert!(
            (x - y).abs() <= 1e-5 * scale,
            "value {i}: cas {x} native {y}"
        );
    }
}

#[test]
fn gradients_are_finite_and_unchanged_next_to_non_finite_splats() {
    let mut r = Rasterizer::new(gpu()).unwrap();
    r.poison = Some(f32::NAN.to_bits());
    let cam = camera();
    let mut rng = Rng::new(18);
    let clean = scene(&mut rng, &cam, 30, 1);
    let want = reference::render(&to_f64(&clean), 1, &cam, &options());
    let up = upstream(
        &mut rng,
        &want,
        &(0..=channel::EXPECTED_DEPTH).collect::<Vec<_>>(),
    );
    let mut dirty = clean.clone();
    let stride = clean.stride();
    for (j, bad) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY]
        .into_iter()
        .enumerate()
    {
        let mut rec = clean.record(j).to_vec();
        rec[(7 * j + 2) % stride] = bad;
        dirty.data.extend_from_slice(&rec);
    }
    let a = gpu_grads(&r, &clean, &cam, &up, r.best_accumulation());
    let b = gpu_grads(&r, &dirty, &cam, &up, r.best_accumulation());
    assert!(b.iter().all(|v| v.is_finite()), "a gradient is not finite");
    assert!(
        b[a.len()..].iter().all(|&v| v == 0.0),
        "culled splats must get zero gradients"
    );
    let scale = largest(&a);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-5 * scale,
            "value {i}: clean {x} dirty {y}"
        );
    }
}

/// Where the adapter has subgroups the backward sums each subgroup's pixels before its atomics;
/// it must give the per-pixel kernel's gradients up to the order of the sums, with both
/// accumulation schemes, at the GPU and CPU tile sizes and at 3 x 3 (nine pixels: a partial
/// subgroup wherever subgroups have more than one lane), on a view the tiles do not divide.
#[test]
fn subgroup_and_per_pixel_backward_agree() {
    use comvs_worker::splat::render::{CPU_TILE, GPU_TILE};
    let gpu = gpu();
    let cam = odd_camera();
    let has_subgroups = gpu.features.contains(wgpu::Features::SUBGROUP);
    for (smooth, seed) in [(false, 41), (true, 42)] {
        let opts = RenderOptions {
            smooth_cutoff: smooth,
            ..options()
        };
        let g = scene(&mut Rng::new(seed), &cam, 300, 1);
        let want = reference::render(&to_f64(&g), 1, &cam, &opts);
        let channels: Vec<usize> = (0..=channel::EXPECTED_DEPTH).collect();
        let up = upstream(&mut Rng::new(seed + 100), &want, &channels);
        for tile in [GPU_TILE, CPU_TILE, 3] {
            let fast = Rasterizer::with_tile(gpu, tile).unwrap();
            let plain = Rasterizer::with_tile_per_pixel(gpu, tile).unwrap();
            assert_eq!(fast.subgroup_backward(), has_subgroups);
            assert!(!plain.subgroup_backward());
            for acc in [Accumulation::CompareExchange, fast.best_accumulation()] {
                let a = gpu_grads_with(&plain, &g, &cam, &up, acc, &opts);
                let b = gpu_grads_with(&fast, &g, &cam, &up, acc, &opts);
                let scale = largest(&a);
                assert!(scale > 0.0, "no gradient at all");
                let worst = largest_difference(&a, &b);
                assert!(
                    worst <= 1e-5 * scale,
                    "smooth {smooth}, tile {tile}, {acc:?}: per-pixel and subgroup gradients \
                     differ by {worst} (scale {scale})"
                );
            }
        }
    }
}

/// The tile size is a per-device speed setting (16 on a GPU, 4 on a CPU): renders are the same
/// bit for bit at every size, the default step cut-off's early termination included, and the
/// gradients the same up to the order of the atomic sums. 3 divides neither side of the view.
#[test]
fn renders_and_gradients_do_not_depend_on_the_tile_size() {
    use comvs_worker::splat::render::{CPU_TILE, GPU_TILE};
    let gpu = gpu();
    let cam = odd_camera();
    for (smooth, seed) in [(false, 31), (true, 32)] {
        let opts = RenderOptions {
            smooth_cutoff: smooth,
            ..options()
        };
        let g = scene(&mut Rng::new(seed), &cam, 200, 1);
        let want = reference::render(&to_f64(&g), 1, &cam, &opts);
        let up = upstream(
            &mut Rng::new(seed + 100),
            &want,
            &[0, 1, 2, channel::ALPHA, 4, 7, 8, 9],
        );
        let run = |tile: u32| {
            let r = Rasterizer::with_tile(gpu, tile).unwrap();
            assert_eq!(r.tile(), tile);
            let gg = g.upload(gpu).unwrap();
            let frame = r.forward(gpu, &gg, &cam, &opts).unwrap();
            let image = gpu.read_back(&frame.image).unwrap();
            let up = gpu.upload("upstream", &up).unwrap();
            let grads = r
                .backward(gpu, &gg, &frame, &up, r.best_accumulation())
                .unwrap();
            (image, gpu.read_back(&grads).unwrap())
        };
        let (image, grads) = run(GPU_TILE);
        let scale = largest(&grads);
        assert!(scale > 0.0, "no gradient at all");
        for tile in [8, CPU_TILE, 3] {
            let (i, gr) = run(tile);
            let what = format!("smooth {smooth}, tile {tile}");
            let differ = image
                .iter()
                .zip(&i)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(
                differ, 0,
                "{what}: {differ} image values differ from 16 x 16 tiles"
            );
            let worst = largest_difference(&grads, &gr);
            assert!(
                worst <= 1e-5 * scale,
                "{what}: gradients differ by {worst} (scale {scale})"
            );
        }
    }
}

/// A view whose sides 3 and 16 do not divide (67 x 50).
fn odd_camera() -> ViewGeometry {
    splat_scene::camera_sized(67, 50)
}

#[test]
fn a_tile_larger_than_a_workgroup_is_refused() {
    assert!(Rasterizer::with_tile(gpu(), 17).is_err());
    assert!(Rasterizer::with_tile(gpu(), 0).is_err());
}

/// The backward's gradient records carry, besides dL/d mean2d (slots 0–1), the per-pixel
/// absolute values of it summed (slots 14–15: AbsGS's statistic, which densification splits
/// by). Both against the CPU reference's per-pixel central differences, with the per-pixel
/// and the subgroup kernels; and the scene must have Gaussians whose pixels pull them in
/// opposite directions (the absolute sum well above the plain one's magnitude), or the test
/// would not tell the two apart.
#[test]
fn absolute_screen_gradients_match_the_reference() {
    use comvs_worker::splat::render::{BackwardBuffers, CPU_TILE, PROJ_STRIDE};
    let gpu = gpu();
    let cam = camera();
    let opts = options();
    let g = scene(&mut Rng::new(51), &cam, 12, 1);
    let data = to_f64(&g);
    let want = reference::render(&data, 1, &cam, &opts);
    let channels: Vec<usize> = (0..=channel::EXPECTED_DEPTH).collect();
    let up = upstream(&mut Rng::new(52), &want, &channels);
    let reference = reference::screen_gradients(&data, 1, &cam, &opts, &up);
    let scale = reference
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(scale > 0.0, "no screen-space gradient at all");
    let cancelling = reference
        .iter()
        .filter(|r| r[2] > 1.5 * r[0].abs() && r[2] > 0.05 * scale)
        .count();
    assert!(cancelling > 0, "no Gaussian with cancelling pulls");
    for r in [
        Rasterizer::with_tile_per_pixel(gpu, CPU_TILE).unwrap(),
        Rasterizer::with_tile(gpu, CPU_TILE).unwrap(),
    ] {
        let gg = g.upload(gpu).unwrap();
        let frame = r.forward(gpu, &gg, &cam, &opts).unwrap();
        let up_gpu = gpu.upload("upstream", &up).unwrap();
        let out = BackwardBuffers::new(gpu, g.len(), g.data.len()).unwrap();
        r.backward_into(gpu, &gg, &frame, &up_gpu, r.best_accumulation(), &out)
            .unwrap();
        let got = gpu.read_back(&out.grad_projected).unwrap();
        for (i, want) in reference.iter().enumerate() {
            let rec = &got[i * PROJ_STRIDE..(i + 1) * PROJ_STRIDE];
            let have = [rec[0], rec[1], rec[14], rec[15]];
            for (k, (&a, &b)) in have.iter().zip(want).enumerate() {
                assert!(
                    (a as f64 - b).abs() <= 2e-3 * scale + 1e-6,
                    "subgroup {}: splat {i} statistic {k}: gpu {a} reference {b} (scale {scale})",
                    r.subgroup_backward()
                );
            }
        }
    }
}
