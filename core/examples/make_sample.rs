//! Builds a small sample capture from a larger one: every N-th image, downscaled, with the
//! sparse model restricted to those images. This is how `samples/bunny-small` was made:
//!
//! ```text
//! cargo run -p comvs-core --example make_sample -- ../shared/datasets/bunny samples/bunny-small 4 2
//! ```

use std::collections::HashMap;
use std::path::Path;

use comvs_core::scene::model::{Point2D, SparseModel, TrackElement};
use comvs_core::scene::{CameraModel, colmap_text};
use image::imageops::FilterType;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!("usage: make_sample SRC DST EVERY DOWNSCALE");
        std::process::exit(2);
    }
    let (src, dst) = (Path::new(&args[1]), Path::new(&args[2]));
    let every: usize = args[3].parse().expect("EVERY");
    let down: u32 = args[4].parse().expect("DOWNSCALE");

    let (model, problems) = colmap_text::read_model(&src.join("sparse/0"));
    assert!(problems.is_empty(), "{problems:?}");
    let mut images = model.images.clone();
    images.sort_by(|a, b| a.name.cmp(&b.name));
    let keep: Vec<_> = images.into_iter().step_by(every).collect();
    let kept_ids: HashMap<u32, ()> = keep.iter().map(|i| (i.id, ())).collect();

    // Points seen by at least two kept images survive; 2D indices are renumbered.
    let mut out = SparseModel::default();
    let s = 1.0 / down as f64;
    for c in &model.cameras {
        let mut c = c.clone();
        assert!(matches!(c.camera.model, CameraModel::Pinhole));
        c.camera.width /= down;
        c.camera.height /= down;
        c.camera.params.iter_mut().for_each(|p| *p *= s);
        out.cameras.push(c);
    }
    let mut new_index: HashMap<(u32, u32), u32> = HashMap::new();
    let surviving: Vec<_> = model
        .points
        .iter()
        .filter(|p| {
            p.track
                .iter()
                .filter(|t| kept_ids.contains_key(&t.image_id))
                .count()
                >= 2
        })
        .collect();
    let surviving_ids: HashMap<u64, ()> = surviving.iter().map(|p| (p.id, ())).collect();
    for img in &keep {
        let mut img = img.clone();
        let mut pts = Vec::new();
        for (k, p) in img.points2d.iter().enumerate() {
            if let Some(pid) = p.point3d_id.filter(|id| surviving_ids.contains_key(id)) {
                new_index.insert((img.id, k as u32), pts.len() as u32);
                pts.push(Point2D {
                    xy: [p.xy[0] * s, p.xy[1] * s],
                    point3d_id: Some(pid),
                });
            }
        }
        img.points2d = pts;
        out.images.push(img);
    }
    for p in surviving {
        let mut p = p.clone();
        p.track = p
            .track
            .iter()
            .filter_map(|t| {
                new_index
                    .get(&(t.image_id, t.point2d_idx))
                    .map(|&i| TrackElement {
                        image_id: t.image_id,
                        point2d_idx: i,
                    })
            })
            .collect();
        out.points.push(p);
    }
    colmap_text::write_model(&dst.join("sparse/0"), &out).expect("write model");

    for sub in ["images", "masks"] {
        std::fs::create_dir_all(dst.join(sub)).expect("mkdir");
        for img in &keep {
            let from = src.join(sub).join(&img.name);
            if !from.exists() {
                continue;
            }
            let im = image::open(&from).expect("decode");
            let (w, h) = (im.width() / down, im.height() / down);
            let filter = if sub == "masks" {
                FilterType::Nearest
            } else {
                FilterType::Triangle
            };
            im.resize_exact(w, h, filter)
                .save(dst.join(sub).join(&img.name))
                .expect("save");
        }
    }
    println!(
        "{}: {} images, {} points",
        dst.display(),
        out.images.len(),
        out.points.len()
    );
}
