//! PatchMatch: the matching cost against its CPU twin, and the algorithm on synthetic scenes
//! with exact ground truth.

use comvs_core::data::DepthMap;
use comvs_core::options::PatchMatchOptions;
use comvs_core::testing::Rng;
use comvs_worker::mvs::patchmatch::cpu::CostInputs;
use comvs_worker::mvs::patchmatch::gpu::{
    FLAG_GEOMETRIC, LevelInputs, LevelState, PatchMatchKernels, PatchMatchParams, source_camera,
};
use comvs_worker::mvs::patchmatch::{MvsError, MvsView, PatchMatch};

mod common;
use common::{camera, gpu, plane_views};

/// Relative depth errors of the pixels of view `i` whose true surface point (on the plane at
/// depth `truth`) is seen, window included, by every other view; invalid pixels count as 1.
fn relative_errors(map: &DepthMap, truth: f32, views: &[MvsView], i: usize) -> Vec<f32> {
    const MARGIN: f64 = 5.0;
    let g = &views[i].geometry;
    let mut e = Vec::new();
    for y in 0..map.height {
        for x in 0..map.width {
            let r = g.intrinsics.unproject(x as f64 + 0.5, y as f64 + 0.5);
            let c = g.pose.centre();
            let p = [
                c[0] + r[0] * truth as f64,
                c[1] + r[1] * truth as f64,
                truth as f64,
            ];
            let seen = (x as f64) >= MARGIN
                && (y as f64) >= MARGIN
                && (x as f64) < g.width as f64 - MARGIN
                && (y as f64) < g.height as f64 - MARGIN
                && views.iter().all(|v| {
                    v.geometry.project(p).is_some_and(|(px, _)| {
                        px[0] >= MARGIN
                            && px[1] >= MARGIN
                            && px[0] < v.geometry.width as f64 - MARGIN
                            && px[1] < v.geometry.height as f64 - MARGIN
                    })
                });
            if !seen {
                continue;
            }
            let d = map.depth[(y * map.width + x) as usize];
            e.push(if d > 0.0 {
                (d - truth).abs() / truth
            } else {
                1.0
            });
        }
    }
    e.sort_by(f32::total_cmp);
    e
}

fn small_opts() -> PatchMatchOptions {
    PatchMatchOptions {
        sub_levels: 1,
        iterations: 4,
        geometric_iterations: 1,
        ..PatchMatchOptions::paper()
    }
}

#[test]
fn fronto_parallel_plane_is_recovered_within_half_a_percent() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = small_opts();
    let views = plane_views(&pm, &opts, 2.0, 3);
    let maps = pm.run(&views, &opts, &mut |_, _, _| {}).unwrap();
    for (i, m) in maps.iter().enumerate() {
        let m = m.as_ref().unwrap();
        // Away from the border, where the window and the sources see the plane.
        let e = relative_errors(m, 2.0, &views, i);
        let median = e[e.len() / 2];
        let within = e.iter().filter(|&&x| x <= 0.005).count() as f64 / e.len() as f64;
        assert!(median < 0.005, "view {i}: median relative error {median}");
        assert!(
            within > 0.9,
            "view {i}: only {:.1}% within 0.5%",
            within * 100.0
        );
    }
}

/// A seed of the plane at `depth` with relative depth noise of ±`noise`/2, normals tilted a
/// little, 5 % of pixels unseeded; trusted (cost 0) where seeded.
fn noisy_plane_seed(v: &MvsView, depth: f64, noise: f64, rng: &mut Rng) -> DepthMap {
    let mut m = DepthMap::empty(v.geometry.width, v.geometry.height);
    for i in 0..m.len() {
        if rng.f64() < 0.05 {
            continue;
        }
        m.depth[i] = (depth * (1.0 + noise * (rng.f64() - 0.5))) as f32;
        let t = 0.1 * (rng.f64() - 0.5) as f32;
        let n = [t, -t * 0.5, -1.0f32];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        m.normal[i] = n.map(|c| c / l);
        m.cost[i] = 0.0;
    }
    m
}

#[test]
fn seeded_refinement_moves_a_noisy_seed_towards_the_truth() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = small_opts();
    let views = plane_views(&pm, &opts, 2.0, 3);
    let mut rng = Rng::new(9);
    let seeds: Vec<Option<DepthMap>> = views
        .iter()
        .map(|v| Some(noisy_plane_seed(v, 2.0, 0.06, &mut rng)))
        .collect();
    let before: f32 = relative_errors(seeds[0].as_ref().unwrap(), 2.0, &views, 0)
        .iter()
        .sum::<f32>();
    let refined = pm.refine(&views, &seeds, &opts, &mut |_, _, _| {}).unwrap();
    let r = refined[0].as_ref().unwrap();
    let e = relative_errors(r, 2.0, &views, 0);
    let after: f32 = e.iter().sum::<f32>();
    assert!(
        after < 0.5 * before,
        "mean error {} -> {}",
        before / e.len() as f32,
        after / e.len() as f32
    );
    assert!(e[e.len() / 2] < 0.005, "median {}", e[e.len() / 2]);
    let conf = r.confidence();
    assert!(conf.iter().all(|c| (0.0..=1.0).contains(c)));
}

#[test]
fn a_view_without_sources_is_skipped_not_fatal() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = small_opts();
    let mut views = plane_views(&pm, &opts, 2.0, 3);
    views[1].sources.clear();
    for v in views.iter_mut() {
        v.sources.retain(|&s| s != 1);
    }
    let maps = pm.run(&views, &opts, &mut |_, _, _| {}).unwrap();
    assert!(maps[1].is_none());
    assert!(maps[0].is_some() && maps[2].is_some());
}

#[test]
fn bad_seeds_are_rejected_with_a_clear_error() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = small_opts();
    let views = plane_views(&pm, &opts, 2.0, 2);
    let mut rng = Rng::new(3);
    let good: Vec<Option<DepthMap>> = views
        .iter()
        .map(|v| Some(noisy_plane_seed(v, 2.0, 0.02, &mut rng)))
        .collect();
    let refine = |seeds: &[Option<DepthMap>]| {
        pm.refine(&views, seeds, &opts, &mut |_, _, _| {})
            .unwrap_err()
            .to_string()
    };
    let mut wrong_size = good.clone();
    wrong_size[1] = Some(DepthMap::empty(10, 10));
    let err = pm
        .refine(&views, &wrong_size, &opts, &mut |_, _, _| {})
        .unwrap_err();
    assert!(
        matches!(&err, MvsError::Seed { view, message } if view == "1" && message.contains("10x10")),
        "{err}"
    );
    let mut nan = good.clone();
    nan[0].as_mut().unwrap().depth[5] = f32::NAN;
    assert!(refine(&nan).contains("NaN at pixel (5, 0)"));
    assert!(refine(&good[..1]).contains("1 seed maps for 2 views"));
    // An alpha-blended (not unit) normal would be re-randomised by the kernel: refused.
    let mut short = good.clone();
    let m = short[1].as_mut().unwrap();
    let i = m.depth.iter().position(|&d| d > 0.0).unwrap();
    m.normal[i] = m.normal[i].map(|c| 0.6 * c);
    let e = refine(&short);
    assert!(e.contains("view 1") && e.contains("length 0.6"), "{e}");
    // Depths outside the view's range (1, 4) and negative depths.
    let mut far = good.clone();
    far[0].as_mut().unwrap().depth[7] = 9.0;
    let e = refine(&far);
    assert!(e.contains("pixel (7, 0) is outside"), "{e}");
    let mut negative = good.clone();
    negative[0].as_mut().unwrap().depth[7] = -1.0;
    assert!(refine(&negative).contains("not a depth"));
    // Seeds with no trusted pixel (DepthMap::empty's cost 2.0 everywhere) would make the
    // geometric term inert.
    let mut untrusted = good.clone();
    for m in untrusted.iter_mut().flatten() {
        m.cost.iter_mut().for_each(|c| *c = 2.0);
    }
    assert!(refine(&untrusted).contains("no view supports"));
}

/// A textureless plane: the photometric cost is the same for every hypothesis, so only the
/// geometric term against the other views' seeds can pull a noisy seed to the surface. It
/// fails when that term is inert (no supporting source depths).
#[test]
fn the_geometric_term_pulls_a_seed_towards_the_other_views_seeds() {
    let gpu = gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = PatchMatchOptions {
        seeded_iterations: 3,
        ..small_opts()
    };
    let textured = plane_views(&pm, &opts, 2.0, 3);
    let views: Vec<MvsView> = textured
        .iter()
        .map(|v| {
            let grey = vec![128u8; v.rgb.len()];
            pm.view_from_pixels(
                v.index,
                &v.name,
                v.geometry,
                grey,
                v.sources.clone(),
                v.depth_range,
                &opts,
            )
            .unwrap()
        })
        .collect();
    let mut rng = Rng::new(11);
    // View 0: ±5 % noise; views 1 and 2: the truth (±0.1 %).
    let seeds: Vec<Option<DepthMap>> = views
        .iter()
        .map(|v| {
            let noise = if v.index == 0 { 0.1 } else { 0.002 };
            Some(noisy_plane_seed(v, 2.0, noise, &mut rng))
        })
        .collect();
    let mean = |m: &DepthMap| {
        let e = relative_errors(m, 2.0, &views, 0);
        e.iter().sum::<f32>() / e.len() as f32
    };
    let before = mean(seeds[0].as_ref().unwrap());
    let refined = pm.refine(&views, &seeds, &opts, &mut |_, _, _| {}).unwrap();
    let after = mean(refined[0].as_ref().unwrap());
    assert!(
        after < 0.5 * before,
        "mean relative error {before:.4} -> {after:.4}: the geometric term did not act"
    );

    // The same seeds with views 1 and 2 left out: nothing to agree with. Propagation still
    // fills the unseeded pixels (which count as error 1 above), but the noise stays.
    let alone = vec![seeds[0].clone(), None, None];
    let refined = pm.refine(&views, &alone, &opts, &mut |_, _, _| {}).unwrap();
    assert!(refined[1].is_none() && refined[2].is_none());
    let after_alone = mean(refined[0].as_ref().unwrap());
    assert!(
        after < 0.5 * after_alone,
        "{before:.4} -> {after:.4} with support, {after_alone:.4} without"
    );
}

/// The kernel's cost (via the init pass on valid planes) equals the CPU twin's.
#[test]
fn matching_cost_matches_cpu_on_random_inputs() {
    let gpu = gpu();
    let kernels = PatchMatchKernels::new(gpu).unwrap();
    let mut rng = Rng::new(21);
    for (case, (w, h, n_src, geometric)) in [
        (1, 1, 1, false),
        (7, 5, 2, false),
        (33, 17, 8, false),
        (24, 20, 3, true),
        (17, 33, 5, true),
    ]
    .into_iter()
    .enumerate()
    {
        let reference = camera(0.0, 0.0, w, h);
        let mut cams = Vec::new();
        let mut images = Vec::new();
        let mut depths = Vec::new();
        for s in 0..n_src {
            let (sw, sh) = (w + s as u32 % 3, h + 1);
            let g = camera(0.1 * (rng.f64() - 0.5), 0.1 * (rng.f64() - 0.5), sw, sh);
            cams.push(source_camera(
                &reference,
                &g,
                &g.intrinsics,
                (sw, sh),
                images.len() as u32,
            ));
            // Smooth-ish random images so windows are textured but not pure noise.
            images.extend((0..sw * sh).map(|_| rng.f64() as f32));
            depths.extend((0..sw * sh).map(|_| {
                if rng.f64() < 0.1 {
                    0.0
                } else {
                    1.5 + rng.f64() as f32
                }
            }));
        }
        let ref_image: Vec<f32> = (0..w * h).map(|_| rng.f64() as f32).collect();
        let planes: Vec<[f32; 4]> = (0..w * h)
            .map(|_| {
                let n = [0.3 * (rng.f64() - 0.5), 0.3 * (rng.f64() - 0.5), -1.0];
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                [
                    (n[0] / l) as f32,
                    (n[1] / l) as f32,
                    (n[2] / l) as f32,
                    (1.0 + 2.0 * rng.f64()) as f32,
                ]
            })
            .collect();
        let opts = PatchMatchOptions::paper();
        let sources = gpu.upload("sources", &cams).unwrap();
        let ref_buf = gpu.upload("ref", &ref_image).unwrap();
        let src_buf = gpu.upload("src", &images).unwrap();
        let depth_buf = gpu.upload("depths", &depths).unwrap();
        let state = LevelState {
            planes: gpu.upload("planes", &planes).unwrap(),
            costs: gpu
                .upload("costs", &vec![f32::NAN; (w * h) as usize])
                .unwrap(),
        };
        let inputs = LevelInputs {
            size: (w, h),
            k: reference.intrinsics,
            ref_image: &ref_buf,
            sources: &sources,
            n_src: n_src as u32,
            src_images: &src_buf,
            src_depths: &depth_buf,
            depth_range: (0.5, 5.0),
        };
        let flags = if geometric { FLAG_GEOMETRIC } else { 0 };
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        kernels
            .init(gpu, &mut enc, &opts, &inputs, &state, flags)
            .unwrap();
        gpu.queue.submit([enc.finish()]);
        let got = gpu.read_back(&state.costs).unwrap();
        let k = reference.intrinsics;
        let cpu = CostInputs {
            params: PatchMatchParams {
                width: w,
                height: h,
                n_src: n_src as u32,
                top_k: opts.top_k,
                fx: k.fx as f32,
                fy: k.fy as f32,
                cx: k.cx as f32,
                cy: k.cy as f32,
                depth_min: 0.5,
                depth_max: 5.0,
                sigma_color: opts.sigma_color,
                bad_cost: opts.bad_cost,
                colour: 0,
                seed: opts.seed,
                perturbation: opts.perturbation,
                geom_weight: opts.geom_weight,
                geom_max: opts.geom_max_px,
                flags,
                iteration: 0,
                sigma_spatial: opts.sigma_spatial,
            },
            sources: &cams,
            ref_image: &ref_image,
            src_images: &images,
            src_depths: &depths,
        };
        let mut worst = 0.0f32;
        for y in 0..h {
            for x in 0..w {
                let p = planes[(y * w + x) as usize];
                let want = cpu.hypothesis_cost(x as i32, y as i32, [p[0], p[1], p[2]], p[3]);
                let have = got[(y * w + x) as usize];
                assert!(have.is_finite(), "case {case}: pixel ({x},{y}) not written");
                worst = worst.max((want - have).abs());
            }
        }
        assert!(
            worst < 2e-3,
            "case {case} ({w}x{h}, {n_src} sources, geometric {geometric}): max |gpu − cpu| = {worst}"
        );
    }
}
