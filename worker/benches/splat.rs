//! Rasterizer benchmark (not a timed test):
//!
//! ```text
//! cargo bench -p comvs-worker --bench splat -- [--splats N]... [--size WxH] [--reps R] [--sh-degree D]
//!     [--tile T]...
//! cargo bench -p comvs-worker --bench splat -- --fit IMAGE [--fit-splats K] [--fit-iters N]
//! cargo bench -p comvs-worker --bench splat -- --scene SPLATS.ply --capture DIR [--views K]
//!     [--max-size N] [--reps R]
//! ```
//!
//! `--scene` times every kernel of a real model's forward and backward passes (see
//! `real_scene`).
//!
//! `--fit` runs the image-fitting check at full size instead (what `comvs fit-image` does):
//! K random Gaussians (default 5000), N Adam iterations (default 300), final PSNR.
//!
//! Random Gaussians filling a 512×384 view (default 10 k, 100 k and 1 M; their screen size
//! shrinks as their number grows, as in a real scene, so the coverage stays similar). For each
//! count: forward and forward + backward wall time of the planar path (RGB, alpha, N, D, depth,
//! expected and median depth) and of the standard 3DGS colour-only path, the median of R runs
//! after one warm-up. Each time includes the forward pass's one read-back (the intersection
//! count) and a final wait for the queue. "bounded" is the trainer's render without that
//! read-back (`forward_bounded`, capacity = count × 1.25 + 1,024), timed side by side in the
//! same run; "Adam step" one optimiser step over every record. Past the device's binding
//! limit (1 M Gaussians with SH degree 3 on lavapipe) the record buffers are bound in
//! windows (`splat::window`). On lavapipe these are CPU times. `--tile T` (repeatable) times
//! rasterizers with T×T tiles side by side (default: the device's, `render::default_tile`).

use std::time::Instant;

use comvs_core::geometry::{IDENTITY, Pose};
use comvs_core::random::Rng;
use comvs_core::scene::Intrinsics;
use comvs_core::scene::ViewGeometry;
use comvs_worker::gpu::lanes::broadcast_lanes;
use comvs_worker::gpu::scan::Scan;
use comvs_worker::gpu::sort::RadixSort;
use comvs_worker::gpu::{Gpu, GpuError};
use comvs_worker::splat::optimizer::GpuAdam;
use comvs_worker::splat::render::OUT_STRIDE;
use comvs_worker::splat::{Gaussians, Rasterizer, RenderOptions};

struct Args {
    splats: Vec<usize>,
    tiles: Vec<u32>,
    size: (u32, u32),
    reps: usize,
    sh_degree: u32,
    fit: Option<String>,
    fit_splats: usize,
    fit_iters: u32,
    /// `--scene PLY --capture DIR`: a trained model rendered from a capture's views.
    scene: Option<String>,
    capture: Option<String>,
    max_size: u32,
    views: usize,
}

fn parse_args() -> Args {
    let mut a = Args {
        splats: Vec::new(),
        tiles: Vec::new(),
        size: (512, 384),
        reps: 3,
        sh_degree: 0,
        fit: None,
        fit_splats: 5000,
        fit_iters: 300,
        scene: None,
        capture: None,
        max_size: 320,
        views: 4,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--splats" => a.splats.push(it.next().unwrap().parse().unwrap()),
            "--tile" => a.tiles.push(it.next().unwrap().parse().unwrap()),
            "--reps" => a.reps = it.next().unwrap().parse().unwrap(),
            "--sh-degree" => a.sh_degree = it.next().unwrap().parse().unwrap(),
            "--fit" => a.fit = it.next(),
            "--scene" => a.scene = it.next(),
            "--capture" => a.capture = it.next(),
            "--max-size" => a.max_size = it.next().unwrap().parse().unwrap(),
            "--views" => a.views = it.next().unwrap().parse().unwrap(),
            "--fit-splats" => a.fit_splats = it.next().unwrap().parse().unwrap(),
            "--fit-iters" => a.fit_iters = it.next().unwrap().parse().unwrap(),
            "--size" => {
                let s = it.next().unwrap();
                let (w, h) = s.split_once('x').expect("--size WxH");
                a.size = (w.parse().unwrap(), h.parse().unwrap());
            }
            "--bench" => {}
            other => panic!("unknown argument {other}"),
        }
    }
    if a.splats.is_empty() {
        a.splats = vec![10_000, 100_000, 1_000_000];
    }
    a
}

fn camera((width, height): (u32, u32)) -> ViewGeometry {
    ViewGeometry {
        width,
        height,
        intrinsics: Intrinsics {
            fx: 0.9 * width as f64,
            fy: 0.9 * width as f64,
            cx: 0.52 * width as f64,
            cy: 0.47 * height as f64,
        },
        pose: Pose {
            rotation: IDENTITY,
            translation: [0.0; 3],
        },
    }
}

fn scene(cam: &ViewGeometry, n: usize, sh_degree: u32) -> Gaussians {
    let mut rng = Rng::new(n as u64);
    let k = cam.intrinsics;
    let footprint = (cam.pixels() as f64 / n as f64).sqrt();
    let mut g = Gaussians::new(sh_degree);
    g.data.reserve(n * g.stride());
    for _ in 0..n {
        let u = rng.f64() * cam.width as f64;
        let v = rng.f64() * cam.height as f64;
        let z = 2.0 + 4.0 * rng.f64();
        let s = (footprint * (0.5 + rng.f64()) * z / k.fx).ln() as f32;
        let q: [f32; 4] = std::array::from_fn(|_| (rng.f64() - 0.5) as f32);
        let rgb: [f32; 3] = std::array::from_fn(|_| rng.f64() as f32);
        g.push(
            [
                ((u - k.cx) / k.fx * z) as f32,
                ((v - k.cy) / k.fy * z) as f32,
                z as f32,
            ],
            q,
            [s, s, s - 2.0],
            (4.0 * rng.f64() - 2.0) as f32,
            rgb,
        );
    }
    g
}

fn wait(gpu: &Gpu) {
    gpu.device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("device poll");
}

/// Median seconds of (forward, forward + backward, bounded forward, Adam step over every
/// record), and the intersection count.
fn time(
    gpu: &Gpu,
    r: &Rasterizer,
    g: &Gaussians,
    cam: &ViewGeometry,
    opt: &RenderOptions,
    reps: usize,
) -> Result<(f64, f64, f64, f64, u32), GpuError> {
    let gg = g.upload(gpu)?;
    let mut up = vec![0.0f32; cam.pixels() * OUT_STRIDE];
    for (i, v) in up.iter_mut().enumerate() {
        *v = ((i % 7) as f32 - 3.0) * 1e-3;
    }
    let up = gpu.upload("upstream", &up)?;
    let acc = r.best_accumulation();
    let (mut fwd, mut both, mut bounded, mut step) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut adam = GpuAdam::new(gpu, g.data.len(), g.stride(), 1e-15)?;
    adam.set_learning_rates(gpu, &vec![1e-4; g.stride()]);
    let mut count = 0;
    let needed = gpu.storage::<u32>("needed", 1)?;
    for rep in 0..=reps {
        let t = Instant::now();
        let frame = r.forward(gpu, &gg, cam, opt)?;
        wait(gpu);
        let tf = t.elapsed().as_secs_f64();
        // The trainer's capacity: the count, a quarter more and 1,024 slots.
        let capacity = frame.intersection_slots + frame.intersection_slots / 4 + 1024;
        let t = Instant::now();
        let _bounded = r.forward_bounded(gpu, &gg, cam, opt, capacity, &needed, 0)?;
        wait(gpu);
        let tc = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let frame2 = r.forward(gpu, &gg, cam, opt)?;
        let grads = r.backward(gpu, &gg, &frame2, &up, acc)?;
        wait(gpu);
        let tb = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        adam.record_step(gpu, &mut enc, &gg.buffer, &grads, g.data.len())?;
        gpu.queue.submit([enc.finish()]);
        wait(gpu);
        let ta = t.elapsed().as_secs_f64();
        count = frame.intersection_slots;
        if rep > 0 {
            fwd.push(tf);
            both.push(tb);
            bounded.push(tc);
            step.push(ta);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok((
        median(&mut fwd),
        median(&mut both),
        median(&mut bounded),
        median(&mut step),
        count,
    ))
}

fn main() {
    let args = parse_args();
    if let (Some(ply), Some(capture)) = (&args.scene, &args.capture) {
        real_scene(&args, ply, capture);
        return;
    }
    let gpu = Gpu::new().expect("GPU");
    let r = Rasterizer::new(&gpu).expect("kernels");
    if let Some(path) = &args.fit {
        fit(&gpu, &r, path, args.fit_splats, args.fit_iters);
        return;
    }
    let cam = camera(args.size);
    let tiles = if args.tiles.is_empty() {
        vec![r.tile()]
    } else {
        args.tiles.clone()
    };
    println!(
        "adapter: {} ({:?}){}; accumulation {:?}; {}x{}, SH degree {}, median of {} runs",
        gpu.adapter.name,
        gpu.adapter.device_type,
        if gpu.is_cpu() { " — CPU timings" } else { "" },
        r.best_accumulation(),
        cam.width,
        cam.height,
        args.sh_degree,
        args.reps
    );
    println!(
        "| splats | tile | intersections | planar fwd ms | planar bounded fwd ms | planar fwd+bwd ms | Adam step ms | colour fwd ms | colour fwd+bwd ms |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (&n, &tile) in args
        .splats
        .iter()
        .flat_map(|n| tiles.iter().map(move |t| (n, t)))
    {
        let r = Rasterizer::with_tile(&gpu, tile).expect("kernels");
        let g = scene(&cam, n, args.sh_degree);
        let planar = RenderOptions::default();
        let colour = RenderOptions {
            planar: false,
            ..planar
        };
        let reps = if n >= 1_000_000 {
            1.max(args.reps / 2)
        } else {
            args.reps
        };
        let p = time(&gpu, &r, &g, &cam, &planar, reps);
        let c = time(&gpu, &r, &g, &cam, &colour, reps);
        match (p, c) {
            (Ok(p), Ok(c)) => println!(
                "| {n} | {tile} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
                p.4,
                p.0 * 1e3,
                p.2 * 1e3,
                p.1 * 1e3,
                p.3 * 1e3,
                c.0 * 1e3,
                c.1 * 1e3
            ),
            (Err(e), _) | (_, Err(e)) => println!("| {n} | {tile} | error: {e} | | | | | | |"),
        }
    }
    println!(
        "\nstable radix sort alone (32-bit keys, N pairs), median of {} runs; the workgroup \
         and the subgroup kernels (histogram, scan blocks, scatter) side by side (the device \
         uses the subgroup ones where it has them):",
        args.reps
    );
    let lanes = broadcast_lanes(&gpu);
    let set = |lanes| {
        (
            Scan::with_subgroup_blocks(&gpu, lanes).expect("scan"),
            RadixSort::with_subgroup_kernels(&gpu, lanes).expect("sort"),
        )
    };
    let workgroup = set(None);
    let subgroup = lanes.map(|l| set(Some(l)));
    for &n in &args.splats {
        let mut line = format!("  {n}:");
        for (name, kernels) in [
            ("workgroup kernels", Some(&workgroup)),
            ("subgroup kernels", subgroup.as_ref()),
        ] {
            let Some((scan, sort)) = kernels else {
                continue;
            };
            match time_sort(&gpu, sort, scan, n as u32, args.reps) {
                Ok(t) => line += &format!(" {name} {:.1} ms", t * 1e3),
                Err(e) => line += &format!(" {name} error: {e}"),
            }
        }
        println!("{line}");
    }
}

/// The depth sort's share of a forward pass.
fn time_sort(
    gpu: &Gpu,
    sort: &RadixSort,
    scan: &Scan,
    n: u32,
    reps: usize,
) -> Result<f64, GpuError> {
    let mut rng = Rng::new(7);
    let keys: Vec<u32> = (0..n).map(|_| (rng.f64() * 4e9) as u32).collect();
    let values: Vec<u32> = (0..n).collect();
    let mut times = Vec::new();
    for rep in 0..=reps {
        let k = gpu.upload("keys", &keys)?;
        let v = gpu.upload("values", &values)?;
        let tk = gpu.storage::<u32>("tmp keys", n as usize)?;
        let tv = gpu.storage::<u32>("tmp values", n as usize)?;
        wait(gpu);
        let t = Instant::now();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        sort.record(gpu, scan, &mut enc, n, 32, &k, &v, &tk, &tv)?;
        gpu.queue.submit([enc.finish()]);
        wait(gpu);
        if rep > 0 {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

fn fit(gpu: &Gpu, r: &Rasterizer, path: &str, splats: usize, iterations: u32) {
    use comvs_worker::splat::fit::{FitOptions, fit_image, load_image};
    let (target, w, h) = load_image(std::path::Path::new(path), None).expect("image");
    let options = FitOptions {
        iterations,
        splats,
        ..Default::default()
    };
    let res = fit_image(gpu, r, &target, (w, h), &options).expect("fit");
    println!(
        "fit {path}: {w}x{h}, {splats} splats, {iterations} iterations on {}: PSNR {:.2} -> {:.2} dB in {:.1} s ({:.0} ms per iteration)",
        gpu.adapter.name,
        res.psnr_curve[0],
        res.psnr,
        res.seconds,
        res.seconds * 1e3 / iterations.max(1) as f64
    );
}

/// `--scene PLY --capture DIR`: the kernels' device time (timestamp queries) for a trained
/// model (a 3DGS PLY, e.g. `comvs train`'s `splats.ply`) rendered from the capture's first
/// `--views` views at `--max-size`: planar forward and backward with a fixed upstream
/// gradient, the subgroup kernels and the per-pixel ones alternating rep by rep.
fn real_scene(args: &Args, ply: &str, capture: &str) {
    // SAFETY: before any device or thread exists.
    unsafe { std::env::set_var(comvs_worker::gpu::device::PROFILE_ENV, "1") };
    let gpu = Gpu::new().expect("GPU");
    let capture = comvs_core::scene::Capture::open(capture).expect("capture");
    let g = Gaussians::read_ply(std::path::Path::new(ply)).expect("scene PLY");
    let gg = g.upload(&gpu).expect("upload");
    let views: Vec<ViewGeometry> = (0..args.views.min(capture.images.len()))
        .map(|i| capture.load_view(i, args.max_size).expect("view").geometry)
        .collect();
    // The device's kernels (subgroup walks where it has subgroups) against the per-pixel
    // ones, same tiles.
    let fast = Rasterizer::new(&gpu).expect("kernels");
    let tile = fast.tile();
    let mut variants = vec![(
        if fast.subgroup_backward() {
            "subgroup kernels"
        } else {
            "per-pixel kernels"
        }
        .to_owned(),
        fast,
    )];
    if variants[0].1.subgroup_backward() {
        let plain = Rasterizer::with_tile_per_pixel(&gpu, tile).expect("kernels");
        variants.push(("per-pixel kernels".to_owned(), plain));
    }
    let opt = RenderOptions::default();
    let acc = variants[0].1.best_accumulation();
    let mut totals: Vec<std::collections::BTreeMap<String, Vec<f64>>> =
        vec![Default::default(); variants.len()];
    let mut pairs = 0u64;
    let mut intersections = 0u64;
    for rep in 0..=args.reps {
        for (vi, (_, r)) in variants.iter().enumerate() {
            gpu.discard_kernel_passes();
            let _ = gpu.take_kernel_times();
            for cam in &views {
                let mut up = vec![0.0f32; cam.pixels() * OUT_STRIDE];
                for (i, v) in up.iter_mut().enumerate() {
                    *v = ((i % 7) as f32 - 3.0) * 1e-3;
                }
                let up = gpu.upload("upstream", &up).expect("upload");
                let frame = r.forward(&gpu, &gg, cam, &opt).expect("forward");
                let _ = r.backward(&gpu, &gg, &frame, &up, acc).expect("backward");
                wait(&gpu);
                gpu.collect_kernel_times().expect("kernel times");
                if rep == 0 && vi == 0 {
                    let last = gpu.read_back(&frame.last_entry).expect("read back");
                    pairs += last.iter().map(|&x| x as u64).sum::<u64>();
                    intersections += frame.intersection_slots as u64;
                }
            }
            let (times, _) = gpu.take_kernel_times();
            if rep > 0 {
                for k in times {
                    totals[vi]
                        .entry(k.kernel.to_owned())
                        .or_default()
                        .push(k.seconds);
                }
            }
        }
    }
    let nv = views.len() as f64;
    println!(
        "{} splats, {} views at {}x{}: {:.0} intersections and {:.0} walked pixel-entry pairs per view; device ms per view, median of {} reps",
        g.len(),
        views.len(),
        views[0].width,
        views[0].height,
        intersections as f64 / nv,
        pairs as f64 / nv,
        args.reps
    );
    for (vi, (name, _)) in variants.iter().enumerate() {
        let mut rows: Vec<(String, f64)> = totals[vi]
            .iter_mut()
            .map(|(k, v)| {
                v.sort_by(f64::total_cmp);
                (k.clone(), v[v.len() / 2] / nv * 1e3)
            })
            .collect();
        rows.sort_by(|a, b| b.1.total_cmp(&a.1));
        let all: f64 = rows.iter().map(|r| r.1).sum();
        println!("  {name}: {all:.1} ms in all");
        for (k, ms) in rows.iter().take(8) {
            println!("    {k:<55} {ms:>8.2} ms");
        }
    }
}
