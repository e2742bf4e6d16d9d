//! A validated capture: cameras, posed images and sparse points, with indices resolved.
//! Build one with [`Capture::open`](super::validate), which refuses invalid input.

use std::path::PathBuf;

use serde::Serialize;

use super::camera::{Camera, Distortion, Intrinsics, fit_size};
use super::model::ModelFormat;
use super::problem::Location;
use crate::geometry::{Pose, Vec3};

/// Default limit on the longer image side, as in the paper.
pub const DEFAULT_MAX_SIZE: u32 = 1600;

#[derive(Debug, Clone)]
pub struct CaptureImage {
    /// The model's IMAGE_ID.
    pub id: u32,
    /// The model's NAME (relative to `images/`, or to the capture for transforms.json).
    pub name: String,
    pub path: PathBuf,
    pub mask_path: Option<PathBuf>,
    /// Index into [`Capture::cameras`].
    pub camera: usize,
    pub pose: Pose,
    /// The image's record in the model.
    pub at: Location,
}

#[derive(Debug, Clone)]
pub struct SparsePoint {
    pub xyz: Vec3,
    pub rgb: [u8; 3],
    pub error: f64,
    /// Indices into [`Capture::images`] of the images observing the point, sorted, unique.
    pub views: Vec<u32>,
}

#[derive(Debug, Clone)]
pub struct Capture {
    pub root: PathBuf,
    pub format: ModelFormat,
    /// The model directory or file the capture was read from.
    pub model_path: PathBuf,
    pub cameras: Vec<Camera>,
    /// Where each camera's record is, same order as `cameras`.
    pub camera_locations: Vec<Location>,
    /// In the model file's order (a view's index is its position in images.bin/txt or in
    /// transforms.json's frames), the order COLMAP's `fused.ply.vis` uses.
    pub images: Vec<CaptureImage>,
    pub points: Vec<SparsePoint>,
    /// Image files under `images/` that no model record names (COLMAP leaves unregistered
    /// images out of the model): skipped, with a warning.
    pub unused_images: Vec<PathBuf>,
}

/// Geometry of one view as the pipeline sees it: undistorted pinhole, resized. The one
/// camera type of MVS, the rasterizer and meshing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViewGeometry {
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub pose: Pose,
}

impl ViewGeometry {
    /// Pixel coordinates and depth of a world point; `None` behind the camera.
    pub fn project(&self, world: Vec3) -> Option<([f64; 2], f64)> {
        let p = self.pose.to_camera(world);
        (p[2] > 0.0).then(|| (self.intrinsics.project(p), p[2]))
    }

    /// Camera centre in world coordinates.
    pub fn centre(&self) -> Vec3 {
        self.pose.centre()
    }

    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn contains(&self, px: [f64; 2]) -> bool {
        px[0] >= 0.0 && px[1] >= 0.0 && px[0] < self.width as f64 && px[1] < self.height as f64
    }
}

impl Capture {
    /// Every file the capture is made of, relative to [`Capture::root`] with `/`
    /// separators: the model files, the images and the masks (what `comvs submit` uploads).
    pub fn input_files(&self) -> Vec<String> {
        let mut files = Vec::new();
        let mut push = |p: &std::path::Path| {
            if let Ok(rel) = p.strip_prefix(&self.root) {
                files.push(rel.to_string_lossy().replace('\\', "/"));
            }
        };
        if self.model_path.is_dir() {
            for name in ["cameras", "images", "points3D"] {
                for ext in ["txt", "bin"] {
                    let p = self.model_path.join(format!("{name}.{ext}"));
                    if p.is_file() {
                        push(&p);
                    }
                }
            }
        } else {
            push(&self.model_path);
        }
        for image in &self.images {
            push(&image.path);
            if let Some(m) = &image.mask_path {
                push(m);
            }
        }
        files.sort();
        files.dedup();
        files
    }

    pub fn camera_of(&self, image: usize) -> &Camera {
        &self.cameras[self.images[image].camera]
    }

    /// Distortion of an image's camera (undistortion happens on load).
    pub fn distortion_of(&self, image: usize) -> Distortion {
        self.camera_of(image).intrinsics().1
    }

    /// The view after undistortion to pinhole and resizing to `max_size` (no decoding).
    pub fn view_geometry(&self, image: usize, max_size: u32) -> ViewGeometry {
        let cam = self.camera_of(image);
        let (k, _) = cam.intrinsics();
        let (w, h) = fit_size(cam.width, cam.height, max_size);
        ViewGeometry {
            width: w,
            height: h,
            intrinsics: k.scaled((cam.width, cam.height), (w, h)),
            pose: self.images[image].pose,
        }
    }

    pub fn views(&self, max_size: u32) -> Vec<ViewGeometry> {
        (0..self.images.len())
            .map(|i| self.view_geometry(i, max_size))
            .collect()
    }

    /// Mean number of images observing a sparse point (0 without points).
    pub fn mean_track_length(&self) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        self.points.iter().map(|p| p.views.len()).sum::<usize>() as f64 / self.points.len() as f64
    }

    /// The world's up direction as the cameras suggest it, snapped to a world axis within
    /// 15°: the mean of the cameras' up vectors (image −y), except for a capture whose cameras
    /// all look down a world Z axis (a nadir drone flight in a Z-up world, where the image up
    /// is just the heading), whose up is opposite the viewing direction. `None` when the
    /// cameras agree on neither. Used to orient exported meshes (glTF is Y-up).
    pub fn up_direction(&self) -> Option<Vec3> {
        use crate::geometry::{add, dot, norm, normalize, scale};
        if self.images.is_empty() {
            return None;
        }
        let n = self.images.len() as f64;
        let (mut up, mut view) = ([0.0; 3], [0.0; 3]);
        for im in &self.images {
            // Row 1 of R is the camera's +y (image down) in world coordinates.
            up = add(up, scale(im.pose.rotation[1], -1.0));
            view = add(view, im.pose.viewing_direction());
        }
        let (up, view) = (scale(up, 1.0 / n), scale(view, 1.0 / n));
        let nadir = norm(view) > 0.8 && normalize(view)[2].abs() > 30f64.to_radians().cos();
        let estimate = if nadir {
            scale(normalize(view), -1.0)
        } else if norm(up) > 0.5 {
            normalize(up)
        } else {
            return None;
        };
        let snap = (0..3)
            .flat_map(|a| {
                [1.0, -1.0].map(|s| {
                    let mut e = [0.0; 3];
                    e[a] = s;
                    e
                })
            })
            .find(|e| dot(*e, estimate) > 15f64.to_radians().cos());
        Some(snap.unwrap_or(estimate))
    }

    /// Axis-aligned bounds of the scene: the 2nd–98th percentile of the sparse points per
    /// axis (robust to stray points), grown to contain all camera centres.
    pub fn scene_bounds(&self) -> SceneBounds {
        let centres: Vec<Vec3> = self.images.iter().map(|i| i.pose.centre()).collect();
        let mut points =
            [0, 1, 2].map(|a| self.points.iter().map(|p| p.xyz[a]).collect::<Vec<f64>>());
        let robust = |v: &mut Vec<f64>| -> Option<(f64, f64)> {
            if v.is_empty() {
                return None;
            }
            v.sort_by(f64::total_cmp);
            let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
            Some((at(0.02), at(0.98)))
        };
        let point_range = points.each_mut().map(robust);
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        for a in 0..3 {
            if let Some((lo, hi)) = point_range[a] {
                min[a] = lo;
                max[a] = hi;
            }
            for c in &centres {
                min[a] = min[a].min(c[a]);
                max[a] = max[a].max(c[a]);
            }
        }
        SceneBounds {
            min,
            max,
            points_min: point_range
                .iter()
                .all(Option::is_some)
                .then(|| point_range.map(|r| r.unwrap().0)),
            points_max: point_range
                .iter()
                .all(Option::is_some)
                .then(|| point_range.map(|r| r.unwrap().1)),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct SceneBounds {
    /// Bounds of sparse points and cameras together.
    pub min: Vec3,
    pub max: Vec3,
    /// Bounds of the sparse points alone (2nd–98th percentile), if there are any.
    pub points_min: Option<Vec3>,
    pub points_max: Option<Vec3>,
}
