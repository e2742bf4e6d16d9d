//! A capture the tests write to disk: a colour-textured plane z = `DEPTH` (world) in front of a
//! sky, seen by a row of cameras at z = 0 looking along +z; COLMAP text model with sparse
//! points on the plane; fused points with normals for MVS initialisation; the exact depth of
//! every pixel.
#![allow(dead_code)]

use std::path::Path;

use comvs_core::data::PointCloud;
use comvs_core::geometry::{IDENTITY, Pose};
use comvs_core::scene::camera::{Camera, CameraModel};
use comvs_core::scene::model::{CameraRecord, ImageRecord, PointRecord, SparseModel, TrackElement};
use comvs_core::scene::{Intrinsics, Location, ViewGeometry, colmap_text};
use comvs_core::testing::Rng;

pub const DEPTH: f64 = 3.0;
/// The plane is textured on |x|, |y| ≤ this; beyond it the sky shows.
pub const HALF_EXTENT: f64 = 1.6;
pub const SKY: [u8; 3] = [150, 170, 200];

pub fn views(n: usize, w: u32, h: u32) -> Vec<ViewGeometry> {
    (0..n)
        .map(|i| {
            let x = 0.5 * (i as f64 / (n - 1).max(1) as f64) - 0.25;
            let y = 0.06 * (i % 2) as f64;
            ViewGeometry {
                width: w,
                height: h,
                intrinsics: Intrinsics {
                    fx: 0.9 * w as f64,
                    fy: 0.9 * w as f64,
                    cx: w as f64 / 2.0,
                    cy: h as f64 / 2.0,
                },
                pose: Pose {
                    rotation: IDENTITY,
                    translation: [-x, -y, 0.0],
                },
            }
        })
        .collect()
}

/// Smooth colour noise on the plane, in [0, 1]³.
pub fn colour(x: f64, y: f64) -> [f64; 3] {
    [
        0.5 + 0.35 * (3.1 * x + 1.3 * (2.0 * y).sin()).sin(),
        0.5 + 0.35 * (2.3 * y - 0.7 * (1.7 * x).cos()).sin(),
        0.5 + 0.3 * (1.9 * (x + y) + 0.5).cos(),
    ]
}

/// The depth (camera z) of pixel (u, v)'s centre ray on the plane, if it hits the textured
/// part.
pub fn plane_depth(view: &ViewGeometry, u: u32, v: u32) -> Option<f64> {
    let c = view.pose.centre();
    let r = view.intrinsics.unproject(u as f64 + 0.5, v as f64 + 0.5);
    let (x, y) = (c[0] + r[0] * DEPTH, c[1] + r[1] * DEPTH);
    (x.abs() <= HALF_EXTENT && y.abs() <= HALF_EXTENT).then_some(DEPTH)
}

/// A finer texture (period ≈ 0.3 units) for tests where matching must tell depths apart.
pub fn fine_colour(x: f64, y: f64) -> [f64; 3] {
    [
        0.5 + 0.4 * (21.0 * x + 3.0 * (9.0 * y).sin()).sin(),
        0.5 + 0.4 * (19.0 * y - 2.0 * (7.0 * x).cos()).sin(),
        0.5 + 0.3 * (13.0 * (x - y) + 0.5).cos(),
    ]
}

fn render(view: &ViewGeometry, colour: fn(f64, f64) -> [f64; 3]) -> Vec<u8> {
    let c = view.pose.centre();
    let k = view.intrinsics;
    let mut rgb = Vec::new();
    for v in 0..view.height {
        for u in 0..view.width {
            let mut acc = [0.0; 3];
            for s in 0..4 {
                let r = k.unproject(
                    u as f64 + 0.25 + 0.5 * (s % 2) as f64,
                    v as f64 + 0.25 + 0.5 * (s / 2) as f64,
                );
                let (x, y) = (c[0] + r[0] * DEPTH, c[1] + r[1] * DEPTH);
                let col = if x.abs() <= HALF_EXTENT && y.abs() <= HALF_EXTENT {
                    colour(x, y)
                } else {
                    SKY.map(|c| c as f64 / 255.0)
                };
                for ch in 0..3 {
                    acc[ch] += col[ch] / 4.0;
                }
            }
            rgb.extend(acc.map(|a| (a * 255.0).round() as u8));
        }
    }
    rgb
}

/// The trainer tests' usual set-up: the capture of `n` views of `w` × `h` written into a
/// temporary folder (its `capture/`), opened, and fused points 0.08 apart on the plane.
pub fn opened_capture(
    n: usize,
    w: u32,
    h: u32,
) -> (tempfile::TempDir, comvs_core::scene::Capture, PointCloud) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("capture");
    write_capture(&root, n, w, h);
    let capture = comvs_core::scene::Capture::open(&root).unwrap();
    (dir, capture, fused_points(0.08))
}

/// Writes the capture (`images/NNNN.png`, `sparse/0/*.txt`) into `dir` and returns its views.
pub fn write_capture(dir: &Path, n: usize, w: u32, h: u32) -> Vec<ViewGeometry> {
    write_capture_with(dir, n, w, h, colour)
}

/// [`write_capture`] with the plane textured by `colour`.
pub fn write_capture_with(
    dir: &Path,
    n: usize,
    w: u32,
    h: u32,
    colour: fn(f64, f64) -> [f64; 3],
) -> Vec<ViewGeometry> {
    let views = views(n, w, h);
    std::fs::create_dir_all(dir.join("images")).unwrap();
    let at = Location::file(dir.join("sparse/0"));
    let mut model = SparseModel::default();
    model.cameras.push(CameraRecord {
        camera: Camera {
            id: 1,
            model: CameraModel::Pinhole,
            width: w,
            height: h,
            params: {
                let k = views[0].intrinsics;
                vec![k.fx, k.fy, k.cx, k.cy]
            },
        },
        at: at.clone(),
    });
    for (i, v) in views.iter().enumerate() {
        let name = format!("{i:04}.png");
        image::RgbImage::from_raw(w, h, render(v, colour))
            .unwrap()
            .save(dir.join("images").join(&name))
            .unwrap();
        model.images.push(ImageRecord {
            id: i as u32 + 1,
            qvec: v.pose.quaternion(),
            tvec: v.pose.translation,
            camera_id: 1,
            name,
            points2d: Vec::new(),
            at: at.clone(),
        });
    }
    let mut rng = Rng::new(8);
    for id in 1..=150u64 {
        let p = [
            (rng.f64() * 2.0 - 1.0) * HALF_EXTENT * 0.9,
            (rng.f64() * 2.0 - 1.0) * HALF_EXTENT * 0.9,
            DEPTH,
        ];
        let track: Vec<TrackElement> = views
            .iter()
            .enumerate()
            .filter(|(_, v)| v.project(p).is_some_and(|(px, _)| v.contains(px)))
            .map(|(i, _)| TrackElement {
                image_id: i as u32 + 1,
                point2d_idx: 0,
            })
            .collect();
        if track.len() >= 2 {
            let c = colour(p[0], p[1]);
            model.points.push(PointRecord {
                id,
                xyz: p,
                rgb: c.map(|v| (v * 255.0) as u8),
                error: 0.5,
                track,
                at: at.clone(),
            });
        }
    }
    colmap_text::write_model(&dir.join("sparse/0"), &model).unwrap();
    views
}

/// Fused points on the textured plane, normals facing the cameras, every 8th dropped so
/// the trainer has gaps to fill.
pub fn fused_points(spacing: f64) -> PointCloud {
    let mut c = PointCloud::default();
    let steps = (2.0 * HALF_EXTENT / spacing) as i32;
    let mut k = 0;
    for i in 0..=steps {
        for j in 0..=steps {
            k += 1;
            if k % 8 == 0 {
                continue;
            }
            let (x, y) = (
                -HALF_EXTENT + i as f64 * spacing,
                -HALF_EXTENT + j as f64 * spacing,
            );
            c.positions.push([x as f32, y as f32, DEPTH as f32]);
            c.normals.push([0.0, 0.0, -1.0]);
            c.colors.push(colour(x, y).map(|v| (v * 255.0) as u8));
            c.confidence.push(1.0);
            c.visibility.push(vec![0, 1]);
        }
    }
    c
}
