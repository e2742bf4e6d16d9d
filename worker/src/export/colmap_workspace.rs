//! A COLMAP dense workspace of our MVS output, laid out as COLMAP's `image_undistorter` and
//! `patch_match_stereo` leave it, so COLMAP's dense tools run on our results:
//! `colmap stereo_fusion --workspace_path DIR/colmap` fuses our depth maps and
//! `colmap delaunay_mesher --input_path DIR/colmap --input_type dense` meshes our points.
//!
//! ```text
//! DIR/colmap/images/NAME                       the undistorted, resized images PatchMatch used
//! DIR/colmap/sparse/{cameras,images,points3D}.bin
//!     PINHOLE cameras at the working size (one per distinct intrinsics), the capture's
//!     IMAGE_IDs, names and poses, in the capture's order; our fused points as points3D, each
//!     observation a points2D entry of its image (COLMAP's fusion picks overlapping views
//!     from these tracks)
//! DIR/colmap/stereo/depth_maps/NAME.geometric.bin   our filtered depth (COLMAP's Mat format)
//! DIR/colmap/stereo/normal_maps/NAME.geometric.bin  camera-frame normals facing the camera
//! DIR/colmap/stereo/patch-match.cfg            each image and its selected source views
//! DIR/colmap/stereo/fusion.cfg                 the images that have a depth map
//! DIR/colmap/fused.ply (+ .vis)                our fused points; visibility indexes images in
//!                                              the order of sparse/images.bin
//! ```

use std::path::Path;

use comvs_core::data::{DepthMap, PointCloud};
use comvs_core::scene::camera::{Camera, CameraModel};
use comvs_core::scene::colmap_binary;
use comvs_core::scene::model::{
    CameraRecord, ImageRecord, Point2D, PointRecord, SparseModel, TrackElement,
};
use comvs_core::scene::{Location, ViewGeometry};

/// One view of the workspace: the capture's IMAGE_ID and CAMERA_ID, name, geometry at the
/// working resolution, RGB8 pixels, its filtered depth map and its source views (indices
/// into the same slice).
pub struct WorkspaceView<'a> {
    pub image_id: u32,
    pub camera_id: u32,
    pub name: &'a str,
    pub geometry: &'a ViewGeometry,
    pub rgb: &'a [u8],
    pub depth: Option<&'a DepthMap>,
    pub sources: &'a [usize],
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

/// `ROOT/NAME + suffix`, refusing a name that leaves `root`: names come from the capture, so
/// never write outside the workspace on their say-so.
fn inside(root: &Path, name: &str, suffix: &str) -> std::io::Result<std::path::PathBuf> {
    let path = comvs_core::paths::join_inside(root, &format!("{name}{suffix}"))
        .map_err(|why| invalid(format!("image name {name:?}: {why}")))?;
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    Ok(path)
}

pub fn write(dir: &Path, views: &[WorkspaceView], cloud: &PointCloud) -> std::io::Result<()> {
    let images_dir = dir.join("images");
    let stereo = dir.join("stereo");
    // Check every name before writing anything.
    for v in views {
        comvs_core::paths::check_relative_path(v.name)
            .map_err(|why| invalid(format!("image name {:?}: {why}", v.name)))?;
    }
    let mut model = SparseModel::default();
    let at = Location::file(dir.join("sparse"));
    let mut camera_of_view = Vec::with_capacity(views.len());
    for v in views {
        let g = v.geometry;
        let k = g.intrinsics;
        let params = vec![k.fx, k.fy, k.cx, k.cy];
        // Views of one capture camera share intrinsics at the working size; keep its id
        // unless another size or intrinsics already took it.
        let same = |c: &CameraRecord| {
            c.camera.width == g.width && c.camera.height == g.height && c.camera.params == params
        };
        let id = match model.cameras.iter().find(|c| same(c)) {
            Some(c) => c.camera.id,
            None => {
                let taken = |id: u32| model.cameras.iter().any(|c| c.camera.id == id);
                let id = if taken(v.camera_id) {
                    (1..).find(|&i| !taken(i)).expect("a free camera id")
                } else {
                    v.camera_id
                };
                model.cameras.push(CameraRecord {
                    camera: Camera {
                        id,
                        model: CameraModel::Pinhole,
                        width: g.width,
                        height: g.height,
                        params,
                    },
                    at: at.clone(),
                });
                id
            }
        };
        camera_of_view.push(id);
    }
    for (v, &camera_id) in views.iter().zip(&camera_of_view) {
        model.images.push(ImageRecord {
            id: v.image_id,
            qvec: v.geometry.pose.quaternion(),
            tvec: v.geometry.pose.translation,
            camera_id,
            name: v.name.to_owned(),
            points2d: Vec::new(),
            at: at.clone(),
        });
    }
    // The fused points as a sparse model: each observation becomes a 2D point of its image.
    for (i, (p, vis)) in cloud.positions.iter().zip(&cloud.visibility).enumerate() {
        let id = i as u64 + 1;
        let world = p.map(f64::from);
        let mut track = Vec::with_capacity(vis.len());
        for &v in vis {
            let Some(view) = views.get(v as usize) else {
                return Err(invalid(format!(
                    "fused point {i} names view {v}; the workspace has {}",
                    views.len()
                )));
            };
            let Some((xy, _)) = view.geometry.project(world) else {
                continue;
            };
            let image = &mut model.images[v as usize];
            track.push(TrackElement {
                image_id: image.id,
                point2d_idx: image.points2d.len() as u32,
            });
            image.points2d.push(Point2D {
                xy,
                point3d_id: Some(id),
            });
        }
        model.points.push(PointRecord {
            id,
            xyz: world,
            rgb: cloud.colors.get(i).copied().unwrap_or([200; 3]),
            error: 0.0,
            track,
            at: at.clone(),
        });
    }

    let mut patch_match_cfg = String::new();
    let mut fusion_cfg = String::new();
    for v in views {
        let g = v.geometry;
        image::RgbImage::from_raw(g.width, g.height, v.rgb.to_vec())
            .expect("RGB buffer matches the view size")
            .save(inside(&images_dir, v.name, "")?)
            .map_err(std::io::Error::other)?;
        let sources: Vec<&str> = v
            .sources
            .iter()
            .filter_map(|&s| views.get(s).map(|s| s.name))
            .collect();
        patch_match_cfg.push_str(&format!("{}\n{}\n", v.name, sources.join(", ")));
        if let Some(m) = v.depth {
            if (m.width, m.height) != (g.width, g.height) {
                return Err(invalid(format!(
                    "{}: depth map {}x{} for a {}x{} view",
                    v.name, m.width, m.height, g.width, g.height
                )));
            }
            let depth = m.depth.iter().map(|&d| if d > 0.0 { d } else { 0.0 });
            write_mat(
                &inside(&stereo.join("depth_maps"), v.name, ".geometric.bin")?,
                m.width,
                m.height,
                1,
                depth,
            )?;
            // COLMAP's Mat stores channels as planes.
            let normals = (0..3).flat_map(|c| m.normal.iter().map(move |n| n[c]));
            write_mat(
                &inside(&stereo.join("normal_maps"), v.name, ".geometric.bin")?,
                m.width,
                m.height,
                3,
                normals,
            )?;
            fusion_cfg.push_str(v.name);
            fusion_cfg.push('\n');
        }
    }
    std::fs::create_dir_all(&stereo)?;
    std::fs::write(stereo.join("patch-match.cfg"), patch_match_cfg)?;
    std::fs::write(stereo.join("fusion.cfg"), fusion_cfg)?;
    colmap_binary::write_model(&dir.join("sparse"), &model)?;
    cloud.write_fused(&dir.join("fused.ply"))
}

/// COLMAP's `Mat<float>` file: the text header `W&H&C&`, then little-endian f32 values, one
/// row-major plane per channel.
fn write_mat(
    path: &Path,
    width: u32,
    height: u32,
    channels: u32,
    values: impl Iterator<Item = f32>,
) -> std::io::Result<()> {
    let mut b = format!("{width}&{height}&{channels}&").into_bytes();
    b.reserve(width as usize * height as usize * channels as usize * 4);
    values.for_each(|v| b.extend(v.to_le_bytes()));
    std::fs::write(path, b)
}

/// Reads a COLMAP `Mat<float>` file: (width, height, channels, values plane by plane).
pub fn read_mat(path: &Path) -> std::io::Result<(u32, u32, u32, Vec<f32>)> {
    let bytes = std::fs::read(path)?;
    let bad = |why: &str| invalid(format!("{}: {why}", path.display()));
    let mut dims = [0u32; 3];
    let mut pos = 0;
    for d in &mut dims {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'&')
            .ok_or_else(|| bad("no W&H&C& header"))?;
        *d = std::str::from_utf8(&bytes[pos..pos + end])
            .ok()
            .and_then(|t| t.trim().parse().ok())
            .ok_or_else(|| bad("header field is not a number"))?;
        pos += end + 1;
    }
    let n = dims.iter().map(|&d| d as usize).product::<usize>();
    let data = &bytes[pos..];
    if data.len() != n * 4 {
        return Err(bad(&format!("{} data bytes for {n} values", data.len())));
    }
    let values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    Ok((dims[0], dims[1], dims[2], values))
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
                image_id: 1,
                camera_id: 1,
                name,
                geometry: &geometry,
                rgb: &rgb,
                depth: None,
                sources: &[],
            }];
            let e = write(&ws, &views, &PointCloud::default()).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{name}: {e}");
            assert_eq!(std::fs::read(&victim).unwrap(), b"keep me");
        }
        let views = [WorkspaceView {
            image_id: 1,
            camera_id: 1,
            name: "sub/ok.png",
            geometry: &geometry,
            rgb: &rgb,
            depth: None,
            sources: &[],
        }];
        write(&ws, &views, &PointCloud::default()).unwrap();
        assert!(ws.join("images/sub/ok.png").is_file());
    }
}
