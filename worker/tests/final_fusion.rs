//! The full method's final points (`mutual::fuse_renders`) on a textured plane: a model that
//! is right on one half of the plane and 20 % too far on the other. Fused as they are, the
//! renders put the wrong half into the points (rendered maps of one model agree across
//! views); refined by a seeded PatchMatch round first (`mesh.fuse_patchmatch`), the wrong
//! half is dropped or moved onto the true plane while the right half stays.

mod common;
mod plane_capture;

use comvs_core::options::PatchMatchOptions;
use comvs_core::scene::Capture;
use comvs_worker::mutual::{RenderFusionOptions, fuse_renders};
use comvs_worker::splat::gaussians::Gaussians;
use plane_capture::{DEPTH, HALF_EXTENT, fine_colour};

/// Where the model is wrong: x > this.
const WRONG_FROM_X: f64 = 0.2;
const WRONG_DEPTH: f64 = DEPTH * 1.2;

/// Opaque planar Gaussians tiling the plane, coloured from its texture, each at depth
/// `depth_at(x)`.
fn tiled_model(depth_at: impl Fn(f64) -> f64) -> Gaussians {
    let mut g = Gaussians::new(0);
    let spacing = 0.03;
    let steps = (2.0 * HALF_EXTENT / spacing) as i32;
    let s = (0.6 * spacing as f32).ln();
    for i in 0..=steps {
        for j in 0..=steps {
            let (x, y) = (
                -HALF_EXTENT + i as f64 * spacing,
                -HALF_EXTENT + j as f64 * spacing,
            );
            let c = fine_colour(x, y);
            g.push(
                [x as f32, y as f32, depth_at(x) as f32],
                [1.0, 0.0, 0.0, 0.0],
                [s, s, -9.0],
                4.0,
                c.map(|v| v as f32),
            );
        }
    }
    g
}

/// The plane's model, the part at x > `WRONG_FROM_X` moved to `WRONG_DEPTH`.
fn half_wrong_model() -> Gaussians {
    tiled_model(|x| if x > WRONG_FROM_X { WRONG_DEPTH } else { DEPTH })
}

/// Fused points split by where the model is wrong: right half (on the plane, off it), wrong
/// half (at the model's wrong depth, on the true plane, elsewhere).
fn split(points: &[[f32; 3]]) -> [usize; 5] {
    let mut n = [0; 5];
    for p in points {
        let (x, z) = (p[0] as f64, p[2] as f64);
        let on_plane = (z - DEPTH).abs() < 0.02 * DEPTH;
        let at_wrong_depth = (z - WRONG_DEPTH).abs() < 0.02 * DEPTH;
        let slot = if x < WRONG_FROM_X - 0.1 {
            if on_plane { 0 } else { 1 }
        } else if x > WRONG_FROM_X + 0.1 {
            if at_wrong_depth {
                2
            } else if on_plane {
                3
            } else {
                4
            }
        } else {
            continue;
        };
        n[slot] += 1;
    }
    n
}

#[test]
fn patchmatch_before_fusion_drops_a_consistently_wrong_surface() {
    let gpu = common::gpu();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    plane_capture::write_capture_with(&root, 5, 128, 96, fine_colour);
    let capture = Capture::open(&root).unwrap();
    let opts = PatchMatchOptions {
        max_size: 128,
        ..PatchMatchOptions::fast()
    };
    let model = half_wrong_model().upload(gpu).unwrap();
    let as_rendered = fuse_renders(
        gpu,
        &capture,
        &model,
        &opts,
        &RenderFusionOptions::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let refined = fuse_renders(
        gpu,
        &capture,
        &model,
        &opts,
        &RenderFusionOptions {
            patchmatch: Some(0.7),
            ..Default::default()
        },
        &mut |_, _| {},
    )
    .unwrap();
    let a = split(&as_rendered.cloud.positions);
    let r = split(&refined.cloud.positions);
    eprintln!(
        "as rendered: {a:?}; refined first: {r:?} \
         (right half on / off the plane; wrong half at the wrong depth / on the plane / elsewhere)"
    );
    // Fused as rendered, the wrong half is in the points.
    assert!(a[0] > 1000 && a[2] > 1000, "{a:?}");
    // Refined, at most a twentieth of it is left; PatchMatch moves much of it onto the true
    // plane; most of the right half stays, and nearly nothing lands elsewhere.
    assert!(r[2] * 20 < a[2], "{r:?} against {a:?}");
    assert!(r[3] * 4 > a[2], "{r:?} against {a:?}");
    assert!(r[0] * 2 > a[0], "{r:?} against {a:?}");
    assert!((r[1] + r[4]) * 20 < r[0] + r[3], "{r:?}");
    // Every view got a filtered map and every point its visibility.
    assert_eq!(refined.maps.len(), 5);
    assert!(refined.maps.iter().all(Option::is_some));
    assert!(refined.cloud.visibility.iter().all(|v| v.len() >= 3));
}

#[test]
fn masks_and_covered_pixels_bound_the_fused_pixels() {
    let gpu = common::gpu();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    let (w, h) = (128u32, 96u32);
    plane_capture::write_capture_with(&root, 5, w, h, fine_colour);
    // Every view's mask keeps its left half only.
    std::fs::create_dir_all(root.join("masks")).unwrap();
    for i in 0..5 {
        let mask =
            image::GrayImage::from_fn(w, h, |x, _| image::Luma([if x < w / 2 { 255 } else { 0 }]));
        mask.save(root.join("masks").join(format!("{i:04}.png")))
            .unwrap();
    }
    let capture = Capture::open(&root).unwrap();
    assert!(capture.images.iter().all(|im| im.mask_path.is_some()));
    let opts = PatchMatchOptions {
        max_size: 128,
        ..PatchMatchOptions::fast()
    };
    let model = tiled_model(|_| DEPTH).upload(gpu).unwrap();
    // Another source covers every view's top half.
    let covered: Vec<Vec<bool>> = (0..5)
        .map(|_| (0..(w * h)).map(|p| p / w < h / 2).collect())
        .collect();
    let right_half = |x: usize, _y: usize| x >= (w / 2) as usize;
    let top_half = |_x: usize, y: usize| y < (h / 2) as usize;
    for patchmatch in [None, Some(0.7)] {
        let fuse_with = |masks: bool, covered: Option<&[Vec<bool>]>| {
            let o = RenderFusionOptions {
                patchmatch,
                masks,
                covered,
            };
            fuse_renders(gpu, &capture, &model, &opts, &o, &mut |_, _| {}).unwrap()
        };
        let masked = fuse_with(true, None);
        let all = fuse_with(false, None);
        let fill = fuse_with(false, Some(&covered));
        eprintln!(
            "{patchmatch:?}: {} points masked, {} without the masks, {} without the covered \
             half ({} pixels left to the other source)",
            masked.cloud.len(),
            all.cloud.len(),
            fill.cloud.len(),
            fill.left_to_others
        );
        // No fused pixel where the masks cut (masked) or the other source covers (fill).
        for (f, outside) in [
            (&masked, &right_half as &dyn Fn(usize, usize) -> bool),
            (&fill, &top_half),
        ] {
            for v in 0..5 {
                let map = f.maps[v].as_ref().unwrap();
                for y in 0..h as usize {
                    for x in 0..w as usize {
                        if outside(x, y) {
                            assert!(
                                !map.is_valid(y * w as usize + x),
                                "{patchmatch:?} view {v} ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
        for v in 0..5 {
            assert!(
                all.filter[v].kept > masked.filter[v].kept * 3 / 2,
                "{patchmatch:?} view {v}"
            );
        }
        assert!(
            all.cloud.len() > masked.cloud.len() * 3 / 2,
            "{patchmatch:?}"
        );
        // Leaving half of every view to the other source leaves about half the points.
        assert!(fill.left_to_others > 0);
        assert!(
            fill.cloud.len() * 4 < all.cloud.len() * 3 && fill.cloud.len() * 4 > all.cloud.len(),
            "{} of {}",
            fill.cloud.len(),
            all.cloud.len()
        );
    }
}
