//! The GPU rasterizer's forward outputs against the CPU f64 reference on seeded random scenes
//! (every output buffer poisoned with NaN first), plus exact-geometry checks of the unbiased
//! depth with an off-centre principal point.

mod splat_scene;

use comvs_core::scene::ViewGeometry;
use comvs_core::testing::Rng;
use comvs_worker::splat::reference;
use comvs_worker::splat::render::tiles;
use comvs_worker::splat::render::{OUT_STRIDE, channel};
use comvs_worker::splat::{Gaussians, Rasterizer, RenderOptions};
use splat_scene::{camera, gpu, scene, to_f64};

fn rasterizer() -> Rasterizer {
    let mut r = Rasterizer::new(gpu()).unwrap();
    r.poison = Some(f32::NAN.to_bits());
    r
}

fn render_gpu(r: &Rasterizer, g: &Gaussians, cam: &ViewGeometry, opt: &RenderOptions) -> Vec<f32> {
    let gpu = gpu();
    let frame = r.forward(gpu, &g.upload(gpu).unwrap(), cam, opt).unwrap();
    gpu.read_back(&frame.image).unwrap()
}

/// Largest |gpu − cpu| of channel `ch` over pixels where `mask` holds.
fn max_err(gpu: &[f32], cpu: &[f64], ch: usize, mask: impl Fn(usize) -> bool) -> f64 {
    let mut worst: f64 = 0.0;
    for p in 0..cpu.len() / OUT_STRIDE {
        let (g, c) = (gpu[p * OUT_STRIDE + ch] as f64, cpu[p * OUT_STRIDE + ch]);
        assert!(g.is_finite(), "channel {ch} pixel {p}: {g}");
        if mask(p) {
            worst = worst.max((g - c).abs());
        }
    }
    worst
}

fn options(smooth: bool) -> RenderOptions {
    RenderOptions {
        background: [0.2, 0.5, 0.8],
        smooth_cutoff: smooth,
        ..Default::default()
    }
}

#[test]
fn forward_matches_cpu_reference_with_smooth_cutoff() {
    let r = rasterizer();
    let cam = camera();
    let opt = options(true);
    for (seed, n, deg) in [(1, 40, 3), (2, 120, 1), (3, 1, 0), (4, 0, 2)] {
        let g = scene(&mut Rng::new(seed), &cam, n, deg);
        let got = render_gpu(&r, &g, &cam, &opt);
        let want = reference::render(&to_f64(&g), deg, &cam, &opt);
        let all = |_| true;
        let what = format!("seed {seed}, {n} splats, SH {deg}");
        // f32 against f64 blending of tens of layers: colours, alpha and normals to 2e-5 of
        // their unit range, distances and depths (2–5 units) to 1e-4.
        for ch in [0, 1, 2, channel::ALPHA, 4, 5, 6, channel::TRANSMITTANCE] {
            let e = max_err(&got, &want, ch, all);
            assert!(e < 2e-5, "{what}: channel {ch} max error {e}");
        }
        for ch in [channel::DISTANCE, channel::EXPECTED_DEPTH] {
            let e = max_err(&got, &want, ch, all);
            assert!(e < 1e-4, "{what}: channel {ch} max error {e}");
        }
        // The unbiased depth D / (−N·r) is a ratio that amplifies rounding where the blended
        // normals nearly cancel: compare where −N·r is at least a fifth of the alpha.
        let k = cam.intrinsics;
        let conditioned = |p: usize| {
            let o = &want[p * OUT_STRIDE..];
            let (u, v) = ((p as u32 % cam.width) as f64, (p as u32 / cam.width) as f64);
            let r = k.unproject(u + 0.5, v + 0.5);
            let den = -(o[4] * r[0] + o[5] * r[1] + o[6] * r[2]);
            o[channel::ALPHA] > 0.05 && den > 0.2 * o[channel::ALPHA]
        };
        let e = max_err(&got, &want, channel::DEPTH, conditioned);
        assert!(e < 1e-3, "{what}: depth max error {e}");
        // The median depth jumps where T crosses 0.5; away from the crossing it must agree.
        let mut same = 0;
        let pixels = cam.pixels();
        for p in 0..pixels {
            let (a, b) = (
                got[p * OUT_STRIDE + channel::MEDIAN_DEPTH] as f64,
                want[p * OUT_STRIDE + channel::MEDIAN_DEPTH],
            );
            same += usize::from((a - b).abs() < 1e-5);
        }
        assert!(
            same * 100 >= pixels * 99,
            "{what}: median depth agrees on {same}/{pixels}"
        );
    }
}

#[test]
fn forward_matches_cpu_reference_with_3dgs_cutoff() {
    let r = rasterizer();
    let cam = camera();
    let opt = options(false);
    for (seed, n) in [(5, 60), (6, 300)] {
        let g = scene(&mut Rng::new(seed), &cam, n, 2);
        let got = render_gpu(&r, &g, &cam, &opt);
        let want = reference::render(&to_f64(&g), 2, &cam, &opt);
        // The step at τ = 1/255 and the early stop at T < 1e-4 may fall differently in f32 and
        // f64 for a pixel sitting on the edge: a contribution of at most ~τ changes there.
        for ch in [0, 1, 2, channel::ALPHA] {
            let e = max_err(&got, &want, ch, |_| true);
            assert!(e < 6e-3, "seed {seed}: channel {ch} max error {e}");
            let mean: f64 = (0..cam.pixels())
                .map(|p| (got[p * OUT_STRIDE + ch] as f64 - want[p * OUT_STRIDE + ch]).abs())
                .sum::<f64>()
                / cam.pixels() as f64;
            assert!(mean < 5e-5, "seed {seed}: channel {ch} mean error {mean}");
        }
    }
}

#[test]
fn colour_path_matches_planar_colour_and_leaves_planar_outputs_zero() {
    let r = rasterizer();
    let cam = camera();
    let g = scene(&mut Rng::new(7), &cam, 80, 3);
    let planar = render_gpu(&r, &g, &cam, &options(false));
    let colour = render_gpu(
        &r,
        &g,
        &cam,
        &RenderOptions {
            planar: false,
            ..options(false)
        },
    );
    for p in 0..cam.pixels() {
        for ch in 0..4 {
            let (a, b) = (planar[p * OUT_STRIDE + ch], colour[p * OUT_STRIDE + ch]);
            assert!((a - b).abs() <= 1e-6, "pixel {p} channel {ch}: {a} vs {b}");
        }
        for ch in channel::NORMAL..channel::TRANSMITTANCE {
            assert_eq!(colour[p * OUT_STRIDE + ch], 0.0, "pixel {p} channel {ch}");
        }
    }
}

/// One opaque, flat Gaussian on a tilted plane: N and D of the single layer give the plane's
/// exact depth along every pixel-centre ray, which only holds with the real principal point.
#[test]
fn depth_is_exact_for_a_tilted_plane_with_off_centre_principal_point() {
    let r = rasterizer();
    let cam = camera();
    let k = cam.intrinsics;
    // Plane through the camera-frame point m with unit normal n (facing the camera).
    let n = comvs_core::geometry::normalize([0.3, -0.2, -1.0]);
    let m = [0.1, 0.05, 3.0];
    // A rotation whose third column is n (the shortest axis).
    let a = comvs_core::geometry::normalize(comvs_core::geometry::cross(n, [0.0, 1.0, 0.0]));
    let b = comvs_core::geometry::cross(n, a);
    let rot_cam = [[a[0], b[0], n[0]], [a[1], b[1], n[1]], [a[2], b[2], n[2]]];
    // World = R_cᵀ (cam − t).
    let rt = comvs_core::geometry::transpose(&cam.pose.rotation);
    let rot_world = comvs_core::geometry::mat_mul(&rt, &rot_cam);
    let q = comvs_core::geometry::rotation_to_quat(&rot_world);
    let mw = comvs_core::geometry::mat_vec(&rt, comvs_core::geometry::sub(m, cam.pose.translation));
    let mut g = Gaussians::new(0);
    g.push(
        mw.map(|c| c as f32),
        q.map(|c| c as f32),
        [3.0f32.ln(), 3.0f32.ln(), 0.001f32.ln()],
        6.0,
        [0.5, 0.5, 0.5],
    );
    let got = render_gpu(&r, &g, &cam, &options(false));
    let mut checked = 0;
    for v in 0..cam.height {
        for u in 0..cam.width {
            let p = (v * cam.width + u) as usize * OUT_STRIDE;
            if got[p + channel::ALPHA] < 0.5 {
                continue;
            }
            let ray = k.unproject(u as f64 + 0.5, v as f64 + 0.5);
            let want = comvs_core::geometry::dot(n, m) / comvs_core::geometry::dot(n, ray);
            let depth = got[p + channel::DEPTH] as f64;
            assert!(
                (depth - want).abs() < 2e-4 * want,
                "pixel ({u}, {v}): depth {depth}, plane {want}"
            );
            checked += 1;
        }
    }
    assert!(checked > cam.pixels() / 2, "only {checked} covered pixels");
}

#[test]
fn non_finite_splats_are_culled_without_touching_the_others() {
    let r = rasterizer();
    let cam = camera();
    let clean = scene(&mut Rng::new(8), &cam, 50, 1);
    let mut dirty = Gaussians::new(1);
    let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    for i in 0..clean.len() {
        dirty.data.extend_from_slice(clean.record(i));
        // After every fifth splat, one with a non-finite value in a rotating field.
        if i % 5 == 0 {
            let mut rec = clean.record(i).to_vec();
            let field = i % rec.len();
            rec[field] = bad[i % 3];
            dirty.data.extend_from_slice(&rec);
        }
    }
    let opt = options(false);
    let a = render_gpu(&r, &clean, &cam, &opt);
    let b = render_gpu(&r, &dirty, &cam, &opt);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(y.is_finite(), "value {i} is {y}");
        assert!((x - y).abs() <= 1e-6, "value {i}: clean {x} dirty {y}");
    }
}

/// The emitted (tile, splat) pairs cover every tile where the reference finds a pixel centre
/// with o·g ≥ τ, come sorted by tile with depth order inside each tile, contain no padding,
/// and are close to that minimal set (the ellipse may meet a tile between pixel centres).
#[test]
fn tile_lists_are_exact_sorted_and_complete() {
    use comvs_worker::splat::render::{CPU_TILE, GPU_TILE};
    for tile in [GPU_TILE, CPU_TILE] {
        let mut r = Rasterizer::with_tile(gpu(), tile).unwrap();
        r.poison = Some(f32::NAN.to_bits());
        check_tile_lists(&r);
    }
}

fn check_tile_lists(r: &Rasterizer) {
    let cam = camera();
    let opt = options(false);
    let g = scene(&mut Rng::new(9), &cam, 150, 0);
    let gpu = gpu();
    let frame = r.forward(gpu, &g.upload(gpu).unwrap(), &cam, &opt).unwrap();
    let keys = gpu.read_back(&frame.tile_keys).unwrap();
    let values = gpu.read_back(&frame.tile_values).unwrap();
    let t = r.tile();
    let (tx, ty) = tiles(&cam, t);
    assert!(
        keys.iter().all(|&k| k < tx * ty),
        "padding or garbage in the tile keys"
    );
    assert!(keys.windows(2).all(|w| w[0] <= w[1]), "not sorted by tile");
    let data = to_f64(&g);
    let proj: Vec<_> = data
        .chunks_exact(g.stride())
        .map(|rec| reference::project(rec, 0, &cam, &opt))
        .collect();
    for w in 0..keys.len().saturating_sub(1) {
        if keys[w] == keys[w + 1] {
            let (a, b) = (values[w] as usize, values[w + 1] as usize);
            let (za, zb) = (proj[a].unwrap().mean_cam[2], proj[b].unwrap().mean_cam[2]);
            assert!(za <= zb, "tile {}: depth order {za} then {zb}", keys[w]);
        }
    }
    let emitted: std::collections::HashSet<(u32, u32)> =
        keys.iter().zip(&values).map(|(&k, &v)| (k, v)).collect();
    assert_eq!(
        emitted.len(),
        keys.len(),
        "a (tile, splat) pair is emitted twice"
    );
    let tau = opt.alpha_threshold as f64;
    let mut needed = std::collections::HashSet::new();
    for (i, p) in proj.iter().enumerate() {
        let Some(p) = p else { continue };
        for v in 0..cam.height {
            for u in 0..cam.width {
                let (dx, dy) = (u as f64 + 0.5 - p.mean2d[0], v as f64 + 0.5 - p.mean2d[1]);
                let [a, b, c] = p.conic;
                let og = p.opacity * (-0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy).exp();
                if og >= tau {
                    needed.insert(((v / t) * tx + u / t, i as u32));
                }
            }
        }
    }
    let missing = needed.difference(&emitted).count();
    assert_eq!(
        missing, 0,
        "{missing} needed (tile, splat) pairs not emitted"
    );
    eprintln!(
        "tile {t}: {} pairs emitted, {} needed",
        emitted.len(),
        needed.len()
    );
    assert!(
        emitted.len() <= needed.len() + needed.len() / 5 + 5,
        "{} pairs emitted for {} needed",
        emitted.len(),
        needed.len()
    );
}

/// A bounded render (no read-back) with room for every intersection is the exact render,
/// bit for bit, and records the count it needed in its own slot only.
#[test]
fn a_bounded_render_with_room_is_the_exact_render_and_records_its_count() {
    // A device of its own: it counts read-backs, which other tests' would disturb.
    let gpu = &comvs_worker::gpu::Gpu::new().unwrap();
    let mut r = Rasterizer::new(gpu).unwrap();
    r.poison = Some(f32::NAN.to_bits());
    let cam = camera();
    for (seed, n, smooth) in [
        (11, 150, false),
        (12, 40, true),
        (13, 1, false),
        (14, 0, false),
    ] {
        let opt = options(smooth);
        let g = scene(&mut Rng::new(seed), &cam, n, 1).upload(gpu).unwrap();
        let exact = r.forward(gpu, &g, &cam, &opt).unwrap();
        let total = exact.intersection_slots;
        let want = gpu.read_back(&exact.image).unwrap();
        for capacity in [total.max(1), total + 37] {
            let needed = gpu.upload("needed", &[0u32, 7, 0]).unwrap();
            let before = gpu.read_backs();
            let frame = r
                .forward_bounded(gpu, &g, &cam, &opt, capacity, &needed, 2)
                .unwrap();
            let got = gpu.read_back(&frame.image).unwrap();
            assert_eq!(gpu.read_backs(), before + 1, "the bounded render read back");
            let what = format!("seed {seed}, {n} splats, capacity {capacity} for {total}");
            assert_eq!(frame.intersection_slots, capacity, "{what}");
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{what}: the image differs from the exact render"
            );
            assert_eq!(gpu.read_back(&needed).unwrap(), [0, 7, total], "{what}");
        }
    }
}

/// A bounded render short of slots drops the farthest Gaussians' intersections: with the
/// capacity ending where the k nearest Gaussians' slots end, it is exactly the render of those
/// k alone; it records the full count; with no slots at all it is the background.
#[test]
fn a_short_bounded_render_renders_its_nearest_gaussians_exactly() {
    let r = rasterizer();
    let cam = camera();
    let gpu = gpu();
    let opt = options(false);
    let all = scene(&mut Rng::new(21), &cam, 120, 1);
    let g = all.upload(gpu).unwrap();
    let exact = r.forward(gpu, &g, &cam, &opt).unwrap();
    let total = exact.intersection_slots;
    let order = gpu.read_back(&exact.depth_order).unwrap();
    let counts = gpu.read_back(&exact.tile_counts).unwrap();
    let mut ends = vec![0u32];
    for &i in &order {
        ends.push(ends.last().unwrap() + counts[i as usize]);
    }
    assert_eq!(*ends.last().unwrap(), total);
    let stride = all.stride();
    for k in [1usize, 30, 80] {
        let capacity = ends[k];
        assert!(capacity < total);
        let needed = gpu.storage::<u32>("needed", 1).unwrap();
        let frame = r
            .forward_bounded(gpu, &g, &cam, &opt, capacity, &needed, 0)
            .unwrap();
        let got = gpu.read_back(&frame.image).unwrap();
        assert_eq!(gpu.read_back(&needed).unwrap(), [total]);
        // The k nearest alone, in their original order.
        let mut nearest: Vec<usize> = order[..k].iter().map(|&i| i as usize).collect();
        nearest.sort_unstable();
        let mut subset = comvs_worker::splat::Gaussians::new(all.sh_degree);
        for i in nearest {
            subset
                .data
                .extend_from_slice(&all.data[i * stride..(i + 1) * stride]);
        }
        let want = render_gpu(&r, &subset, &cam, &opt);
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-6,
            "{k} nearest in {capacity} of {total} slots: max difference {worst}"
        );
    }
    let needed = gpu.storage::<u32>("needed", 1).unwrap();
    let frame = r
        .forward_bounded(gpu, &g, &cam, &opt, 0, &needed, 0)
        .unwrap();
    let got = gpu.read_back(&frame.image).unwrap();
    assert_eq!(gpu.read_back(&needed).unwrap(), [total]);
    for p in got.chunks_exact(OUT_STRIDE) {
        assert_eq!(&p[..3], &opt.background, "no slots: background only");
        assert_eq!(p[channel::ALPHA], 0.0);
    }
}

/// The trainer's capacities: a view's first render is exact and sets its capacity; later
/// renders read nothing back; a render that outgrew its capacity is counted and grown at the
/// next sync, after which the view renders exactly again.
#[test]
fn view_capacities_measure_once_and_grow_at_a_sync() {
    use comvs_worker::splat::render::ViewCapacities;
    // A device of its own: it counts read-backs, which other tests' would disturb.
    let gpu = &comvs_worker::gpu::Gpu::new().unwrap();
    let r = Rasterizer::new(gpu).unwrap();
    let cam = camera();
    let opt = options(false);
    let small = scene(&mut Rng::new(31), &cam, 20, 0).upload(gpu).unwrap();
    let large = scene(&mut Rng::new(32), &cam, 3000, 0).upload(gpu).unwrap();
    let mut caps = ViewCapacities::new(gpu, 2).unwrap();
    let first = caps.forward(&r, gpu, &small, 1, &cam, &opt).unwrap();
    assert_eq!(caps.exact_renders, 1);
    assert!(caps.capacity(1) > first.intersection_slots);
    assert_eq!(caps.capacity(0), 0);
    let before = gpu.read_backs();
    let short = caps.forward(&r, gpu, &large, 1, &cam, &opt).unwrap();
    assert_eq!(gpu.read_backs(), before, "a bounded render read back");
    let exact_large = r.forward(gpu, &large, &cam, &opt).unwrap();
    assert!(short.intersection_slots < exact_large.intersection_slots);
    assert_eq!(caps.sync(gpu).unwrap(), 1);
    assert_eq!(caps.overflows, 1);
    assert!(caps.capacity(1) >= exact_large.intersection_slots);
    let again = caps.forward(&r, gpu, &large, 1, &cam, &opt).unwrap();
    let (a, b) = (
        gpu.read_back(&again.image).unwrap(),
        gpu.read_back(&exact_large.image).unwrap(),
    );
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_eq!(caps.sync(gpu).unwrap(), 0);
    assert_eq!(caps.exact_renders, 1);
}

/// Where the adapter has subgroups the forward walks each subgroup's pixels in lockstep,
/// branch-free, lane 0 loading the records (`splat_rasterize_subgroup.wgsl`): it must render
/// what the per-pixel kernel renders, planar and colour-only, both cut-offs, every tile size,
/// on views the tiles do not divide (a 62×45 view leaves partial tiles on both edges).
#[test]
fn subgroup_forward_matches_per_pixel_forward() {
    let gpu = gpu();
    let has_subgroups = gpu.features.contains(wgpu::Features::SUBGROUP);
    let cam = splat_scene::camera_sized(62, 45);
    let mut compared = 0;
    for tile in [4, 8, 16] {
        let mut fast = Rasterizer::with_tile(gpu, tile).unwrap();
        let mut plain = Rasterizer::with_tile_per_pixel(gpu, tile).unwrap();
        fast.poison = Some(f32::NAN.to_bits());
        plain.poison = Some(f32::NAN.to_bits());
        assert_eq!(fast.subgroup_backward(), has_subgroups);
        for (seed, n, deg) in [(11, 150, 1), (12, 1, 0), (13, 0, 0)] {
            let g = scene(&mut Rng::new(seed), &cam, n, deg);
            let gg = g.upload(gpu).unwrap();
            for smooth in [false, true] {
                for planar in [true, false] {
                    let opt = RenderOptions {
                        planar,
                        ..options(smooth)
                    };
                    let a = fast.forward(gpu, &gg, &cam, &opt).unwrap();
                    let b = plain.forward(gpu, &gg, &cam, &opt).unwrap();
                    let (ia, ib) = (
                        gpu.read_back(&a.image).unwrap(),
                        gpu.read_back(&b.image).unwrap(),
                    );
                    let what =
                        format!("tile {tile}, seed {seed}, smooth {smooth}, planar {planar}");
                    assert_eq!(
                        gpu.read_back(&a.last_entry).unwrap(),
                        gpu.read_back(&b.last_entry).unwrap(),
                        "{what}: entries walked"
                    );
                    for (i, (x, y)) in ia.iter().zip(&ib).enumerate() {
                        assert!(x.is_finite(), "{what}: value {i} is {x}");
                        // The same blends in the same order; only contraction into fused
                        // multiply-adds may differ between the two kernels.
                        assert!(
                            (x - y).abs() <= 1e-6 * (1.0 + y.abs()),
                            "{what}: channel {} of pixel {}: {x} against {y}",
                            i % OUT_STRIDE,
                            i / OUT_STRIDE
                        );
                    }
                    compared += 1;
                }
            }
        }
    }
    assert_eq!(compared, 36);
}
