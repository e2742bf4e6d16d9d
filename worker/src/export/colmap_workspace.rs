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

use comvs_core::data::PointCloud;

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
        // Names come from the capture: never write outside the workspace on their say-so.
        let path = comvs_core::paths::join_inside(&images_dir, v.name).map_err(|why| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("image name {:?}: {why}", v.name),
            )
        })?;
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        image::RgbImage::from_raw(g.width, g.height, v.rgb.to_vec())
            .expect("RGB buffer matches the view size")
            .save(&path)
            .map_err(std::io::Error::other)?;
    }
    colmap_binary::write_model(&dir.join("sparse"), &model)?;
    cloud.write_fused(&dir.join("fused.ply"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use comvs_core::geometry::Pose;
    use comvs_core::scene::Intrinsics;

    /// Regression (hardening issue, found 1): the workspace image path came from the capture's
    /// NAME unchecked, so `../`… or an absolute name overwrote a file outside the workspace.
    #[test]
    fn names_outside_the_workspace_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let ws = dir.path().join("ws");
        let victim = dir.path().join("victim.png");
        std::fs::write(&victim, b"keep me").unwrap();
        let geometry = ViewGeometry {
            width: 2,
            height: 1,
            intrinsics: Intrinsics {
                fx: 1.0,
                fy: 1.0,
                cx: 1.0,
                cy: 0.5,
            },
            pose: Pose::from_quat_translation([1.0, 0.0, 0.0, 0.0], [0.0; 3]),
        };
        let rgb = [0u8; 6];
        for name in ["../victim.png", victim.to_str().unwrap()] {
            let views = [WorkspaceView {
                name,
                geometry: &geometry,
                rgb: &rgb,
            }];
            let e = write(&ws, &views, &PointCloud::default()).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{name}: {e}");
            assert_eq!(std::fs::read(&victim).unwrap(), b"keep me");
        }
        let views = [WorkspaceView {
            name: "sub/ok.png",
            geometry: &geometry,
            rgb: &rgb,
        }];
        write(&ws, &views, &PointCloud::default()).unwrap();
        assert!(ws.join("images/sub/ok.png").is_file());
    }
}
