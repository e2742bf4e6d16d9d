//! Source-view selection on the bundled sample and on synthetic captures with known overlap
//! (an aerial grid with obliques, separate orbits, a camera facing away).

use comvs_core::geometry::{self, Pose};
use comvs_core::options::ViewSelectionOptions;
use comvs_core::scene::{Capture, Intrinsics, ViewGeometry};
use comvs_core::testing;
use comvs_worker::mvs::view_selection::{SelectionMethod, select_source_views};

/// Rank of `j` among all other views of `i` by distance between `places` (0 = nearest).
fn distance_rank(places: &[[f64; 3]], i: usize, j: usize) -> usize {
    let dj = geometry::distance(places[i], places[j]);
    (0..places.len())
        .filter(|&k| k != i && k != j && geometry::distance(places[i], places[k]) < dj)
        .count()
}

/// Where each view looks: its optical axis at the median depth of the ground-truth points it
/// sees. (Aerial obliques and nadir shots far apart can look at the same place.)
fn look_at_points(views: &[ViewGeometry], truth: &Capture) -> Vec<[f64; 3]> {
    views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut depths: Vec<f64> = truth
                .points
                .iter()
                .filter(|p| p.views.contains(&(i as u32)))
                .map(|p| v.pose.to_camera(p.xyz)[2])
                .collect();
            depths.sort_by(f64::total_cmp);
            let d = depths[depths.len() / 2];
            geometry::add(
                v.pose.centre(),
                geometry::scale(v.pose.viewing_direction(), d),
            )
        })
        .collect()
}

/// `best_rank`: how near the best source must be (frustum overlap is coarser than tracks).
fn check_spatial_neighbours(name: &str, capture: &Capture, truth: &Capture, best_rank: usize) {
    let views = capture.views(1600);
    let centres: Vec<[f64; 3]> = views.iter().map(|v| v.pose.centre()).collect();
    let targets = look_at_points(&views, truth);
    // A source is a spatial neighbour when its camera or what it looks at is among the nearest.
    let rank =
        |i: usize, j: usize| distance_rank(&centres, i, j).min(distance_rank(&targets, i, j));
    let sel = select_source_views(capture, &views, &ViewSelectionOptions::default());
    let n = views.len();
    // "The nearer half" of a small capture still has to hold up to 8 sources.
    let near = (n / 2).max(8.min(n - 1));
    if std::env::var_os("COMVS_DEBUG_RANKS").is_some() {
        for (i, src) in sel.sources.iter().enumerate() {
            let r: Vec<usize> = src.iter().map(|s| rank(i, s.index)).collect();
            eprintln!("{name} {i}: {r:?}");
        }
    }
    for (i, src) in sel.sources.iter().enumerate() {
        assert!(!src.is_empty(), "{name}: view {i} has no source views");
        assert!(src.len() <= 8);
        // The best source is one of the closest views; all of them lie in the nearer half.
        assert!(
            rank(i, src[0].index) < best_rank,
            "{name}: view {i} best {src:?}"
        );
        for s in src {
            assert_ne!(s.index, i);
            assert!(
                rank(i, s.index) < near,
                "{name}: view {i} source {} rank {}",
                s.index,
                rank(i, s.index)
            );
            assert!((3.0..=60.0).contains(&s.angle_deg), "{s:?}");
        }
        assert!(
            src.windows(2).all(|w| w[0].score >= w[1].score),
            "ranked best first"
        );
    }
    // And on average they are among the very nearest.
    let ranks: Vec<usize> = sel
        .sources
        .iter()
        .enumerate()
        .flat_map(|(i, s)| s.iter().map(move |s| (i, s.index)))
        .map(|(i, j)| rank(i, j))
        .collect();
    let mean = ranks.iter().sum::<usize>() as f64 / ranks.len() as f64;
    // Among the very nearest: an eighth of the views, or a few for a small capture.
    assert!(
        mean < (n as f64 / 8.0).max(2.5),
        "{name}: mean neighbour rank {mean:.1}"
    );
}

#[test]
fn object_orbit_sources_are_spatial_neighbours() {
    let capture = Capture::open(testing::sample()).unwrap();
    check_spatial_neighbours("bunny-small", &capture, &capture, 8);
}

#[test]
fn aerial_sources_are_spatial_neighbours() {
    let capture = aerial_capture();
    check_spatial_neighbours("aerial", &capture, &capture, 8);
}

#[test]
fn frustum_fallback_without_sparse_points() {
    for (name, truth) in [
        ("bunny-small", Capture::open(testing::sample()).unwrap()),
        ("aerial", aerial_capture()),
    ] {
        let mut capture = truth.clone();
        capture.points.clear();
        let views = capture.views(1600);
        let sel = select_source_views(&capture, &views, &ViewSelectionOptions::default());
        assert_eq!(sel.method, SelectionMethod::FrustumOverlap);
        check_spatial_neighbours(
            &format!("{name} without points"),
            &capture,
            &truth,
            views.len() / 4,
        );
    }
}

/// A drone flight over uneven ground, as the aerial benchmark scenes are: a 6 × 6 nadir grid
/// 15 units up with 4 units between shots, plus 8 obliques on a ring around it, and 3,000
/// sparse points on the ground seen by every camera they project into.
fn aerial_capture() -> Capture {
    let nadir = |c: [f64; 3]| {
        // x right = world x, y down = world −y, z forward = world −z.
        let rotation = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        Pose {
            rotation,
            translation: geometry::scale(geometry::mat_vec(&rotation, c), -1.0),
        }
    };
    let mut poses = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            poses.push(nadir([i as f64 * 4.0 - 10.0, j as f64 * 4.0 - 10.0, 15.0]));
        }
    }
    poses.extend(ring([0.0, 0.0, 0.0], 26.0, 8).into_iter().map(|v| v.pose));
    let views: Vec<ViewGeometry> = poses
        .iter()
        .map(|&pose| ViewGeometry {
            pose,
            ..look_at([1.0, 0.0, 0.0], [0.0; 3])
        })
        .collect();
    let mut capture = capture_of(&views, Vec::new());
    let geometry = capture.views(1600);
    let mut rng = testing::Rng::new(11);
    capture.points = (0..3000)
        .map(|_| {
            let (x, y) = (rng.f64() * 28.0 - 14.0, rng.f64() * 28.0 - 14.0);
            let xyz = [x, y, 0.8 * (x * 0.3).sin() * (y * 0.2).cos()];
            let views = geometry
                .iter()
                .enumerate()
                .filter(|(_, g)| g.project(xyz).is_some_and(|(px, _)| g.contains(px)))
                .map(|(k, _)| k as u32)
                .collect();
            comvs_core::scene::SparsePoint {
                xyz,
                rgb: [0; 3],
                error: 0.0,
                views,
            }
        })
        .filter(|p| p.views.len() >= 2)
        .collect();
    capture
}

/// A ring of `n` cameras at `radius` around `centre`, looking at it from 30° above.
fn ring(centre: [f64; 3], radius: f64, n: usize) -> Vec<ViewGeometry> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            let c = geometry::add(centre, [radius * a.cos(), radius * a.sin(), radius * 0.577]);
            look_at(c, centre)
        })
        .collect()
}

fn look_at(c: [f64; 3], target: [f64; 3]) -> ViewGeometry {
    let z = geometry::normalize(geometry::sub(target, c));
    let x = geometry::normalize(geometry::cross(z, [0.0, 0.0, 1.0]));
    let y = geometry::cross(z, x);
    let rotation = [x, y, z];
    let translation = geometry::scale(geometry::mat_vec(&rotation, c), -1.0);
    ViewGeometry {
        width: 160,
        height: 120,
        intrinsics: Intrinsics {
            fx: 150.0,
            fy: 150.0,
            cx: 80.0,
            cy: 60.0,
        },
        pose: Pose {
            rotation,
            translation,
        },
    }
}

fn capture_of(views: &[ViewGeometry], points: Vec<comvs_core::scene::SparsePoint>) -> Capture {
    let mut cap = Capture::open(testing::sample()).unwrap();
    cap.images.truncate(1);
    let template = cap.images[0].clone();
    cap.images = views
        .iter()
        .enumerate()
        .map(|(k, v)| comvs_core::scene::CaptureImage {
            id: k as u32 + 1,
            name: format!("{k}.png"),
            pose: v.pose,
            ..template.clone()
        })
        .collect();
    cap.points = points;
    cap
}

#[test]
fn views_without_overlap_are_never_chosen() {
    // Two orbits around objects 1,000 units apart: nothing is shared between the groups.
    let mut views = ring([0.0, 0.0, 0.0], 3.0, 8);
    views.extend(ring([1000.0, 0.0, 0.0], 3.0, 8));
    // Sparse points on each object, observed by every camera of its own ring that sees them.
    let mut rng = testing::Rng::new(3);
    let mut points = Vec::new();
    for (group, centre) in [(0u32, [0.0, 0.0, 0.0]), (1, [1000.0, 0.0, 0.0])] {
        for _ in 0..400 {
            let p = [0, 1, 2].map(|a| centre[a] + rng.f64() - 0.5);
            let seen: Vec<u32> = (group * 8..group * 8 + 8)
                .filter(|&v| {
                    views[v as usize]
                        .project(p)
                        .is_some_and(|(px, _)| views[v as usize].contains(px))
                })
                .collect();
            points.push(comvs_core::scene::SparsePoint {
                xyz: p,
                rgb: [0; 3],
                error: 0.0,
                views: seen,
            });
        }
    }
    for (label, pts) in [("covisibility", points), ("frustum overlap", Vec::new())] {
        let cap = capture_of(&views, pts);
        let sel = select_source_views(&cap, &views, &ViewSelectionOptions::default());
        for (i, src) in sel.sources.iter().enumerate() {
            assert!(!src.is_empty(), "{label}: view {i} found no source");
            for s in src {
                assert_eq!(
                    s.index / 8,
                    i / 8,
                    "{label}: view {i} chose {} from the other group",
                    s.index
                );
            }
        }
    }
}

#[test]
fn a_view_facing_away_gets_no_sources() {
    let mut views = ring([0.0, 0.0, 0.0], 3.0, 6);
    // A camera beside the ring looking away from the object.
    views.push(look_at([3.0, 0.0, 1.7], [30.0, 0.0, 1.7]));
    let cap = capture_of(&views, Vec::new());
    let sel = select_source_views(&cap, &views, &ViewSelectionOptions::default());
    assert!(sel.sources[6].is_empty(), "{:?}", sel.sources[6]);
    assert!(
        sel.sources[..6]
            .iter()
            .all(|s| s.iter().all(|s| s.index != 6))
    );
}

/// The same model written in another order (as COLMAP's `model_converter` rewrites it:
/// images and points reversed) gives the same sources and scores (interop issue, found 6).
#[test]
fn source_views_do_not_depend_on_the_model_file_order() {
    let dir = comvs_core::testing::copy_capture(&comvs_core::testing::sample());
    let sparse = dir.path().join("sparse/0");
    let (mut model, _) = comvs_core::scene::colmap_text::read_model(&sparse);
    model.images.reverse();
    model.points.reverse();
    comvs_core::scene::colmap_text::write_model(&sparse, &model).unwrap();
    assert_same_selection(&comvs_core::testing::sample(), dir.path());
}

/// The same with the model COLMAP itself rewrites (`colmap model_converter` to binary, which
/// lists the images in another order); skipped without `colmap`.
#[test]
fn source_views_are_the_same_on_a_model_colmap_rewrote() {
    let dir = comvs_core::testing::copy_capture(&comvs_core::testing::sample());
    let sparse = dir.path().join("sparse/0");
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let converted = comvs_core::testing::run_colmap([
        "model_converter".as_ref(),
        "--input_path".as_ref(),
        sparse.as_os_str(),
        "--output_path".as_ref(),
        bin.as_os_str(),
        "--output_type".as_ref(),
        "BIN".as_ref(),
    ]);
    if converted.is_none() {
        return;
    }
    std::fs::remove_dir_all(&sparse).unwrap();
    std::fs::rename(&bin, &sparse).unwrap();
    assert_same_selection(&comvs_core::testing::sample(), dir.path());
}

/// Source views and scores by image name agree between two captures of one model whose
/// files list the images in different orders.
fn assert_same_selection(a: &std::path::Path, b: &std::path::Path) {
    let by_name = |root: &std::path::Path| {
        let capture = Capture::open(root).unwrap();
        let views = capture.views(256);
        let selection = select_source_views(&capture, &views, &ViewSelectionOptions::default());
        let mut out: Vec<(String, Vec<(String, f64)>)> = capture
            .images
            .iter()
            .zip(&selection.sources)
            .map(|(im, src)| {
                let list = src
                    .iter()
                    .map(|s| (capture.images[s.index].name.clone(), s.score))
                    .collect();
                (im.name.clone(), list)
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        (capture.images[0].name.clone(), out)
    };
    let (first_a, a) = by_name(a);
    let (first_b, b) = by_name(b);
    assert_ne!(
        first_a, first_b,
        "the rewritten model lists the images in another order"
    );
    assert_eq!(a, b);
}
