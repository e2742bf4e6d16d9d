//! The sparse model as read from disk, before validation: COLMAP's cameras, images and
//! points3D records, each remembering where it came from so problems can name it.

use super::camera::Camera;
use super::problem::Location;

/// A 2D feature of an image and the 3D point it observes, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2D {
    pub xy: [f64; 2],
    pub point3d_id: Option<u64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CameraRecord {
    pub camera: Camera,
    pub at: Location,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ImageRecord {
    pub id: u32,
    /// (w, x, y, z), world-to-camera rotation.
    pub qvec: [f64; 4],
    pub tvec: [f64; 3],
    pub camera_id: u32,
    pub name: String,
    pub points2d: Vec<Point2D>,
    pub at: Location,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackElement {
    pub image_id: u32,
    pub point2d_idx: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PointRecord {
    pub id: u64,
    pub xyz: [f64; 3],
    pub rgb: [u8; 3],
    pub error: f64,
    pub track: Vec<TrackElement>,
    pub at: Location,
}

/// An image record that could not be parsed, with whatever identity could be recovered, so
/// that its file and the tracks naming it are not reported as further problems.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RejectedImage {
    pub id: Option<u32>,
    pub name: Option<String>,
}

/// The three files of a COLMAP model (or their equivalent from transforms.json).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SparseModel {
    pub cameras: Vec<CameraRecord>,
    pub images: Vec<ImageRecord>,
    pub points: Vec<PointRecord>,
    pub rejected_images: Vec<RejectedImage>,
    /// Mask files the model names per IMAGE_ID (transforms.json's `mask_path`), relative to
    /// the capture; images without one use `masks/NAME`.
    pub masks: std::collections::HashMap<u32, String>,
}

/// Which on-disk format a model came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelFormat {
    ColmapText,
    ColmapBinary,
    Nerfstudio,
}

impl SparseModel {
    /// Equality of the data, ignoring where each record was read from.
    pub fn same_data(&self, other: &SparseModel) -> bool {
        let cams = |m: &SparseModel| {
            m.cameras
                .iter()
                .map(|c| c.camera.clone())
                .collect::<Vec<_>>()
        };
        let imgs = |m: &SparseModel| {
            m.images
                .iter()
                .map(|i| {
                    (
                        i.id,
                        i.qvec,
                        i.tvec,
                        i.camera_id,
                        i.name.clone(),
                        i.points2d.clone(),
                    )
                })
                .collect::<Vec<_>>()
        };
        let pts = |m: &SparseModel| {
            m.points
                .iter()
                .map(|p| (p.id, p.xyz, p.rgb, p.error, p.track.clone()))
                .collect::<Vec<_>>()
        };
        cams(self) == cams(other) && imgs(self) == imgs(other) && pts(self) == pts(other)
    }
}
