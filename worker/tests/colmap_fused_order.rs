//! COLMAP's own `stereo_fusion` output is read with the image order COLMAP meant (interop
//! issue, found 1). The fixture `fixtures/colmap-fused/` is a COLMAP dense workspace of the
//! bundled sample at 80 px: `sparse/` rewritten by COLMAP 3.8's `model_converter` (which lists
//! the images in reverse IMAGE_ID order), our depth maps in `stereo/depth_maps/`, and
//! `fused.ply` + `fused.ply.vis` written by COLMAP 3.8's `stereo_fusion`
//! (`--StereoFusion.min_num_pixels 3`). `.vis` indexes images by their position in
//! `sparse/images.bin`, not by IMAGE_ID.

use std::path::{Path, PathBuf};

use comvs_core::scene::{Capture, ViewGeometry};
use comvs_core::testing;
use comvs_worker::export::colmap_workspace::read_mat;
use comvs_worker::mesh::run::load_points;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/colmap-fused")
}

/// The fraction of (point, view) observations whose depth agrees within 2 % with the view's
/// depth map at the point's pixel; `view_of(v)` names the capture view a `.vis` entry means.
fn depth_consistent(
    ws: &Path,
    capture: &Capture,
    visibility: &[Vec<u32>],
    positions: &[[f32; 3]],
    view_of: impl Fn(u32) -> usize,
) -> f64 {
    let views: Vec<ViewGeometry> = capture.views(4096);
    let depth: Vec<(u32, Vec<f32>)> = capture
        .images
        .iter()
        .map(|im| {
            let (w, _, _, d) =
                read_mat(&ws.join(format!("stereo/depth_maps/{}.geometric.bin", im.name))).unwrap();
            (w, d)
        })
        .collect();
    let (mut good, mut all) = (0, 0);
    for (p, vis) in positions.iter().zip(visibility) {
        for &v in vis {
            let view = view_of(v);
            all += 1;
            let Some((px, z)) = views[view].project(p.map(f64::from)) else {
                continue;
            };
            if !views[view].contains(px) {
                continue;
            }
            let (w, d) = &depth[view];
            let map = d[px[1] as usize * *w as usize + px[0] as usize] as f64;
            if map > 0.0 && ((z - map) / map).abs() < 0.02 {
                good += 1;
            }
        }
    }
    good as f64 / all as f64
}

#[test]
fn colmap_visibility_follows_the_images_bin_order() {
    let ws = fixture();
    let capture = Capture::open(&ws).unwrap();
    // COLMAP's file order is not IMAGE_ID order in this fixture.
    let ids: Vec<u32> = capture.images.iter().map(|i| i.id).collect();
    assert!(ids.windows(2).any(|w| w[0] > w[1]), "{ids:?}");
    let cloud = load_points(&ws.join("fused.ply"), &capture).unwrap();
    assert!(cloud.len() > 50);
    let ok = depth_consistent(&ws, &capture, &cloud.visibility, &cloud.positions, |v| {
        v as usize
    });
    // Read as IMAGE_ID order (the old behaviour), most observations land on the wrong view.
    let mut by_id: Vec<usize> = (0..capture.images.len()).collect();
    by_id.sort_by_key(|&i| capture.images[i].id);
    let misread = depth_consistent(&ws, &capture, &cloud.visibility, &cloud.positions, |v| {
        by_id[v as usize]
    });
    eprintln!("depth-consistent: {ok:.3} in file order, {misread:.3} in IMAGE_ID order");
    // A fused point is the mean of several pixels at 80 px, so not every view agrees exactly.
    assert!(ok > 0.85, "{ok:.3} of observations depth-consistent");
    assert!(misread < 0.5, "{misread:.3} consistent when misread");
}

/// For each fused point of the workspace `ws`, the names of the views that see it (sorted),
/// as loaded against `capture`.
fn view_names(capture: &Capture, ws: &Path) -> Vec<Vec<String>> {
    load_points(&ws.join("fused.ply"), capture)
        .unwrap()
        .visibility
        .iter()
        .map(|l| {
            let mut n: Vec<String> = l
                .iter()
                .map(|&v| capture.images[v as usize].name.clone())
                .collect();
            n.sort();
            n
        })
        .collect()
}

/// The same COLMAP points meshed against a capture whose model has another image order (the
/// bundled sample, IMAGE_ID order): the workspace's `sparse/` beside `fused.ply` says what the
/// indices mean, and they are mapped to the capture's views by name.
#[test]
fn colmap_visibility_is_mapped_by_name_to_another_capture() {
    let ws = fixture();
    let own = Capture::open(&ws).unwrap();
    let expected = view_names(&own, &ws);
    let sample = Capture::open(testing::sample()).unwrap();
    let got = view_names(&sample, &ws);
    assert_eq!(got, expected);

    // A workspace model naming an image the capture lacks is a clear error, not a misread.
    let dir = tempfile::tempdir().unwrap();
    for f in ["fused.ply", "fused.ply.vis"] {
        std::fs::copy(ws.join(f), dir.path().join(f)).unwrap();
    }
    let (mut model, _) = comvs_core::scene::colmap_binary::read_model(&ws.join("sparse"));
    model.images[0].name = "elsewhere.png".into();
    comvs_core::scene::colmap_binary::write_model(&dir.path().join("sparse"), &model).unwrap();
    let e = load_points(&dir.path().join("fused.ply"), &sample)
        .unwrap_err()
        .to_string();
    assert!(e.contains("elsewhere.png") && e.contains("sparse"), "{e}");
}
