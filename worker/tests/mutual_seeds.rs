//! Mutual supervision's seeds made on the device where the renders lie: the seed kernel
//! against its CPU twin (`mutual::seed_from_render`) on seeded random frames with every edge
//! case of the seed rule, and a refinement from device seeds against the same refinement from
//! the host seeds the twin makes.

use comvs_core::data::DepthMap;
use comvs_core::testing::Rng;
use comvs_worker::gpu::{Gpu, GpuBuffer};
use comvs_worker::mutual::{MIN_SEED_ALPHA, SeedKernel, seed_from_render};
use comvs_worker::mvs::patchmatch::{DeviceSeed, PatchMatch};
use comvs_worker::splat::render::{OUT_STRIDE, channel};
use comvs_worker::splat::train::RenderedGeometry;

mod common;
mod plane_capture;
use common::{gpu, plane_views};

const MAX_COST: f32 = 0.3;

/// A random frame of `pixels` pixels whose depths straddle `range` and whose alphas straddle
/// the seed threshold and the trust cut-off, with NaN, ±inf, 0 and negative depths, zero,
/// NaN and huge normals sprinkled in.
fn frame(rng: &mut Rng, pixels: usize, (lo, hi): (f32, f32)) -> Vec<f32> {
    let mut img = vec![0.0f32; pixels * OUT_STRIDE];
    for p in 0..pixels {
        let o = &mut img[p * OUT_STRIDE..(p + 1) * OUT_STRIDE];
        let r = rng.f64();
        o[channel::DEPTH] = match (r * 20.0) as u32 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => 0.0,
            3 => -1.0,
            4 => lo,
            5 => hi,
            _ => lo - 0.5 + (hi - lo + 1.0) * rng.f64() as f32,
        };
        o[channel::ALPHA] = match (rng.f64() * 10.0) as u32 {
            0 => MIN_SEED_ALPHA,
            1 => 1.0 - MAX_COST,
            2 => f32::NAN,
            _ => rng.f64() as f32,
        };
        let n: [f32; 3] = std::array::from_fn(|_| (rng.f64() as f32 - 0.5) * 2.0);
        let n = match (rng.f64() * 20.0) as u32 {
            0 => [0.0; 3],
            1 => [f32::NAN, 0.0, 1.0],
            2 => [3e38, 3e38, 0.0],
            _ => n,
        };
        o[channel::NORMAL..channel::NORMAL + 3].copy_from_slice(&n);
    }
    img
}

/// The seed buffers as the CPU twin makes them: planes, the trusted depth, the counts.
fn cpu_seed(img: &[f32], (w, h): (u32, u32), range: (f32, f32)) -> (DepthMap, usize, usize) {
    let m = seed_from_render((w, h), &RenderedGeometry::from_frame(img), range);
    let seeded = m.depth.iter().filter(|&&d| d > 0.0).count();
    let trusted = m
        .depth
        .iter()
        .zip(&m.cost)
        .filter(|&(&d, &c)| d > 0.0 && c <= MAX_COST)
        .count();
    (m, seeded, trusted)
}

fn seed_on_device(
    gpu: &Gpu,
    kernel: &SeedKernel,
    image: &GpuBuffer<f32>,
    (w, h): (u32, u32),
    range: (f32, f32),
    counts: (&GpuBuffer<u32>, u32),
) -> DeviceSeed {
    let seed = DeviceSeed::new(gpu, w, h).unwrap();
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    kernel
        .record(gpu, &mut enc, image, &seed, range, MAX_COST, counts)
        .unwrap();
    gpu.queue.submit([enc.finish()]);
    seed
}

#[test]
fn seeds_made_on_the_device_match_their_cpu_twin() {
    let gpu = gpu();
    let kernel = SeedKernel::new(gpu).unwrap();
    let range = (1.5, 3.5);
    for (seed, (w, h)) in [
        (1u64, (1u32, 1u32)),
        (2, (17, 5)),
        (3, (64, 48)),
        (4, (257, 3)),
    ] {
        let img = frame(&mut Rng::new(seed), (w * h) as usize, range);
        let image = gpu.upload("frame", &img).unwrap();
        let counts = gpu.upload("counts", &[7u32, 7, 0, 0]).unwrap();
        let s = seed_on_device(gpu, &kernel, &image, (w, h), range, (&counts, 1));
        let planes = gpu.read_back(&s.planes).unwrap();
        let source = gpu.read_back(&s.source_depth).unwrap();
        let (m, seeded, trusted) = cpu_seed(&img, (w, h), range);
        let what = format!("{w}x{h}");
        assert_eq!(
            gpu.read_back(&counts).unwrap(),
            [7, 7, seeded as u32, trusted as u32],
            "{what}: counts (slot 1; slot 0 untouched)"
        );
        assert!(seeded > 0 || w * h < 10, "{what}: nothing seeded");
        for p in 0..(w * h) as usize {
            let d = m.depth[p];
            if d > 0.0 {
                assert_eq!(planes[p][3], d, "{what} pixel {p}: depth");
                for c in 0..3 {
                    let e = (planes[p][c] - m.normal[p][c]).abs();
                    assert!(
                        e <= 1e-6,
                        "{what} pixel {p}: normal {:?} vs {:?}",
                        planes[p],
                        m.normal[p]
                    );
                }
            } else {
                assert_eq!(
                    planes[p],
                    [0.0, 0.0, 0.0, -1.0],
                    "{what} pixel {p}: unseeded"
                );
            }
            let want = if d > 0.0 && m.cost[p] <= MAX_COST {
                d
            } else {
                0.0
            };
            assert_eq!(source[p], want, "{what} pixel {p}: trusted depth");
        }
    }
}

/// The plane views' renders as a trainer would hand them over: the true depth with noise
/// (±10 % in view 0, ±0.1 % elsewhere), normals not of unit length (alpha-blended), most
/// pixels opaque enough to seed.
fn plane_frames(rng: &mut Rng, n: usize, (w, h): (u32, u32)) -> Vec<Vec<f32>> {
    (0..n)
        .map(|i| {
            let noise = if i == 0 { 0.2 } else { 0.002 };
            let mut img = vec![0.0f32; (w * h) as usize * OUT_STRIDE];
            for o in img.chunks_exact_mut(OUT_STRIDE) {
                let a = 0.3 + 0.7 * rng.f64() as f32;
                o[channel::ALPHA] = a;
                o[channel::DEPTH] = 2.0 * (1.0 + noise * (rng.f64() as f32 - 0.5));
                o[channel::NORMAL] = a * 0.05 * (rng.f64() as f32 - 0.5);
                o[channel::NORMAL + 1] = a * 0.05 * (rng.f64() as f32 - 0.5);
                o[channel::NORMAL + 2] = -a;
            }
            img
        })
        .collect()
}

#[test]
fn a_refinement_from_device_seeds_equals_the_refinement_from_host_seeds() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let mut opts = comvs_core::options::PatchMatchOptions {
        sub_levels: 1,
        iterations: 4,
        seeded_iterations: 2,
        ..comvs_core::options::PatchMatchOptions::paper()
    };
    opts.filter.max_cost = MAX_COST;
    // Untextured views, so that the geometric term (the other views' trusted seed depths) is
    // what moves view 0's noisy seed: a kernel that got them wrong gives another refinement.
    let views: Vec<_> = plane_views(&pm, &opts, 2.0, 4)
        .iter()
        .map(|v| {
            pm.view_from_pixels(
                v.index,
                &v.name,
                v.geometry,
                vec![128u8; v.rgb.len()],
                v.sources.clone(),
                v.depth_range,
                &opts,
            )
            .unwrap()
        })
        .collect();
    let size = (views[0].geometry.width, views[0].geometry.height);
    let frames = plane_frames(&mut Rng::new(17), views.len(), size);
    let kernel = SeedKernel::new(gpu).unwrap();
    let counts = gpu.storage::<u32>("counts", 2 * views.len()).unwrap();
    // View 3 left out: it is neither refined nor a support.
    let device: Vec<Option<DeviceSeed>> = views
        .iter()
        .zip(&frames)
        .enumerate()
        .map(|(i, (v, f))| {
            (i < 3).then(|| {
                let image = gpu.upload("frame", f).unwrap();
                seed_on_device(
                    gpu,
                    &kernel,
                    &image,
                    size,
                    v.depth_range,
                    (&counts, i as u32),
                )
            })
        })
        .collect();
    let host: Vec<Option<DepthMap>> = views
        .iter()
        .zip(&frames)
        .enumerate()
        .map(|(i, (v, f))| {
            (i < 3).then(|| seed_from_render(size, &RenderedGeometry::from_frame(f), v.depth_range))
        })
        .collect();
    let from_device = pm
        .refine_seeded(&views, &device, &opts, &mut |_, _, _| {})
        .unwrap();
    let from_host = pm.refine(&views, &host, &opts, &mut |_, _, _| {}).unwrap();
    assert!(from_device[3].is_none() && from_host[3].is_none());
    for i in 0..3 {
        let (a, b) = (
            from_device[i].as_ref().unwrap(),
            from_host[i].as_ref().unwrap(),
        );
        let differ = a
            .depth
            .iter()
            .zip(&b.depth)
            .filter(|(x, y)| (*x - *y).abs() > 1e-5 * y.abs().max(1.0))
            .count();
        let valid = a.depth.iter().filter(|&&d| d > 0.0).count();
        eprintln!(
            "view {i}: {differ} of {} pixels differ, {valid} valid",
            a.depth.len()
        );
        assert!(valid > a.depth.len() / 2, "view {i}: {valid} valid pixels");
        assert_eq!(differ, 0, "view {i}: the two refinements differ");
    }
}

/// The refiner refuses a render of the wrong size and a view it does not have, naming them.
#[test]
fn the_refiner_names_a_render_it_cannot_seed() {
    use comvs_worker::mutual::PatchMatchRefiner;
    use comvs_worker::splat::train::DepthRefiner;
    let gpu = gpu();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    plane_capture::write_capture(&root, 3, 64, 48);
    let capture = comvs_core::scene::Capture::open(&root).unwrap();
    let opts = comvs_core::options::PatchMatchOptions::fast();
    let mut refiner = PatchMatchRefiner::new(gpu, &capture, 64, &opts, 0.7).unwrap();
    let small = gpu.storage::<f32>("small", 10 * OUT_STRIDE).unwrap();
    let e = refiner.seed(1, &small).unwrap_err().to_string();
    assert!(
        e.contains("the render of view 0001") && e.contains("64x48"),
        "{e}"
    );
    let right = gpu.storage::<f32>("right", 64 * 48 * OUT_STRIDE).unwrap();
    let e = refiner.seed(3, &right).unwrap_err().to_string();
    assert!(e.contains("no view 3"), "{e}");
    // A round whose seeds are all transparent renders: nothing to refine from, said so.
    refiner.seed(0, &right).unwrap();
    refiner.seed(1, &right).unwrap();
    let refined = refiner.refine().unwrap();
    assert_eq!(refined.pixels_seeded, 0);
}
