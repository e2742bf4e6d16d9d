//! A COLMAP dense workspace of our MVS output, laid out as COLMAP's `image_undistorter` does,
//! so `colmap delaunay_mesher --input_path DIR/colmap --input_type dense` meshes our points:
//!
//! ```text
//! DIR/colmap/images/NAME        the undistorted, resized images PatchMatch used
//! DIR/colmap/sparse/            binary model: one PINHOLE camera per view, poses, no points
//! DIR/colmap/fused.ply (+ .vis) our fused points; visibility indexes images in model order
//! ```

use std::path::Path;

use comvs_core::scene::camera::{Camera, CameraModel};
use comvs_core::scene::colmap_binary;
use comvs_core::scene::model::{CameraRecord, ImageRecord, SparseModel};
use comvs_core::scene::{Location, ViewGeometry};

use super::ply;
use crate::mvs::fusion::PointCloud;

/// One view of the workspace: name, geometry at the working resolution, RGB8 pixels.
pub struct WorkspaceView<'a> {
    pub name: &'a str,
    pub geometry: &'a ViewGeometry,
    pub rgb: &'a [u8],
}

pub fn write(dir: &Path, views: &[WorkspaceView], cloud: &PointCloud) -> std::io::Result<()> {
    let images_dir = dir.join("images");
    let mut model = SparseModel::default();
    let at = Location::file(dir.join("sparse"));
    for (i, v) in views.iter().enumerate() {
        let id = i as u32 + 1;
        let g = v.geometry;
        let k = g.intrinsics;
        model.cameras.push(CameraRecord {
            camera: Camera {
                id,
                model: CameraModel::Pinhole,
                width: g.width,
                height: g.height,
                params: vec![k.fx, k.fy, k.cx, k.cy],
            },
            at: at.clone(),
        });
        model.images.push(ImageRecord {
            id,
            qvec: g.pose.quaternion(),
            tvec: g.pose.translation,
            camera_id: id,
            name: v.name.to_owned(),
            points2d: Vec::new(),
            at: at.clone(),
        });
        let path = images_dir.join(v.name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        image::RgbImage::from_raw(g.width, g.height, v.rgb.to_vec())
            .expect("RGB buffer matches the view size")
            .save(&path)
            .map_err(std::io::Error::other)?;
    }
    colmap_binary::write_model(&dir.join("sparse"), &model)?;
    ply::write_fused(&dir.join("fused.ply"), cloud)
}
