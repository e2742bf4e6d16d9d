//! nerfstudio `transforms.json`, converted to the COLMAP conventions used everywhere else.
//!
//! Conventions: each frame's `transform_matrix` is camera-to-world with OpenGL camera axes
//! (x right, y up, z backwards). We flip the camera's y and z axes to get COLMAP's (x right,
//! y down, z forward) and invert to world-to-camera. When the file has `applied_transform`
//! (nerfstudio's `ns-process-data` writes it when it re-axes a COLMAP world), we undo it, so
//! the world frame is the original one and ground truth in that frame lines up.
//!
//! Intrinsics `fl_x, fl_y, cx, cy, w, h` and optional `k1, k2, p1, p2` are read at the top level
//! and may be overridden per frame. `camera_model` must be `OPENCV` (the default) or `PINHOLE`.
//! The file has no sparse points; view selection then falls back to frustum overlap.

use std::path::Path;

use serde_json::Value;

use super::camera::{Camera, CameraModel};
use super::model::{CameraRecord, ImageRecord, SparseModel};
use super::problem::{CaptureProblem, Location};
use crate::geometry::{self, Mat3};

pub const TRANSFORMS: &str = "transforms.json";

/// Per-camera intrinsics keys, in the order of the OPENCV parameter vector.
const INTRINSIC_KEYS: [&str; 8] = ["fl_x", "fl_y", "cx", "cy", "k1", "k2", "p1", "p2"];

pub fn read_model(path: &Path) -> (SparseModel, Vec<CaptureProblem>) {
    let mut problems = Vec::new();
    let mut model = SparseModel::default();
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            problems.push(parse_problem(path, "$", format!("cannot read: {e}")));
            return (model, problems);
        }
    };
    let root: Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            problems.push(CaptureProblem::Parse {
                at: Location::line(path, e.line()),
                field: "json".into(),
                message: e.to_string(),
            });
            return (model, problems);
        }
    };
    let model_name = root
        .get("camera_model")
        .and_then(Value::as_str)
        .unwrap_or("OPENCV");
    if !matches!(model_name, "OPENCV" | "PINHOLE") {
        problems.push(parse_problem(
            path,
            "camera_model",
            format!("unsupported camera model {model_name:?} (supported: OPENCV, PINHOLE)"),
        ));
        return (model, problems);
    }
    let undo = match root.get("applied_transform") {
        None => None,
        Some(v) => match matrix_rows(v, 3) {
            Some(rows) => Some(rows),
            None => {
                problems.push(parse_problem(
                    path,
                    "applied_transform",
                    "expected a 3×4 matrix",
                ));
                None
            }
        },
    };
    let Some(frames) = root.get("frames").and_then(Value::as_array) else {
        problems.push(parse_problem(path, "frames", "missing or not an array"));
        return (model, problems);
    };

    for (i, frame) in frames.iter().enumerate() {
        let field = |f: &str| format!("frames[{i}].{f}");
        let Some(file_path) = frame.get("file_path").and_then(Value::as_str) else {
            problems.push(parse_problem(
                path,
                field("file_path"),
                "missing or not a string",
            ));
            continue;
        };
        let camera = match frame_camera(&root, frame, i) {
            Ok(c) => c,
            Err((f, m)) => {
                problems.push(parse_problem(path, f, m));
                continue;
            }
        };
        let Some(c2w) = frame
            .get("transform_matrix")
            .and_then(|v| matrix_rows(v, 4))
        else {
            problems.push(parse_problem(
                path,
                field("transform_matrix"),
                "missing or not a 4×4 (or 3×4) matrix of numbers",
            ));
            continue;
        };
        let (rotation, tvec) = world_to_camera(&c2w, undo.as_ref());
        let camera_id = match model.cameras.iter().find(|c| {
            c.camera
                == Camera {
                    id: c.camera.id,
                    ..camera.clone()
                }
        }) {
            Some(c) => c.camera.id,
            None => {
                let id = model.cameras.len() as u32 + 1;
                model.cameras.push(CameraRecord {
                    camera: Camera { id, ..camera },
                    at: Location::json(path, format!("frames[{i}]")),
                });
                id
            }
        };
        model.images.push(ImageRecord {
            id: i as u32 + 1,
            qvec: geometry::rotation_to_quat(&rotation),
            tvec,
            camera_id,
            name: file_path.trim_start_matches("./").to_owned(),
            points2d: Vec::new(),
            at: Location::json(path, format!("frames[{i}]")),
        });
        // Rotation orthonormality is lost by the quaternion; check it here where it is visible.
        if let Some(message) = rotation_defect(&c2w) {
            problems.push(CaptureProblem::BadPose {
                at: Location::json(path, field("transform_matrix")),
                image_id: i as u32 + 1,
                field: "transform_matrix",
                message,
            });
        }
    }
    (model, problems)
}

fn parse_problem(
    path: &Path,
    field: impl Into<String>,
    message: impl Into<String>,
) -> CaptureProblem {
    let field = field.into();
    CaptureProblem::Parse {
        at: Location::json(path, field.clone()),
        field,
        message: message.into(),
    }
}

/// The camera of a frame: per-frame keys override the top-level ones.
fn frame_camera(root: &Value, frame: &Value, i: usize) -> Result<Camera, (String, String)> {
    let get = |key: &str| frame.get(key).or_else(|| root.get(key));
    let number = |key: &str, required: bool| -> Result<f64, (String, String)> {
        match get(key) {
            Some(v) => v
                .as_f64()
                .ok_or_else(|| (format!("frames[{i}].{key}"), "not a number".to_owned())),
            None if required => Err((key.to_owned(), "missing".to_owned())),
            None => Ok(0.0),
        }
    };
    let size = |key: &str| -> Result<u32, (String, String)> {
        get(key)
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok())
            .ok_or_else(|| {
                (
                    key.to_owned(),
                    "missing or not a positive integer".to_owned(),
                )
            })
    };
    let mut params = Vec::with_capacity(8);
    for (k, key) in INTRINSIC_KEYS.iter().enumerate() {
        params.push(number(key, k < 4)?);
    }
    let distorted = params[4..].iter().any(|&v| v != 0.0);
    let model = if distorted {
        CameraModel::Opencv
    } else {
        CameraModel::Pinhole
    };
    params.truncate(model.param_count());
    Ok(Camera {
        id: 0,
        model,
        width: size("w")?,
        height: size("h")?,
        params,
    })
}

/// Rows of a matrix given as nested arrays, at least `min_rows` × 4.
fn matrix_rows(v: &Value, min_rows: usize) -> Option<Vec<[f64; 4]>> {
    let rows = v.as_array()?;
    if rows.len() < min_rows.min(3) || rows.len() > 4 {
        return None;
    }
    rows.iter()
        .map(|r| {
            let r = r.as_array()?;
            if r.len() != 4 {
                return None;
            }
            let mut out = [0.0; 4];
            for (o, x) in out.iter_mut().zip(r) {
                *o = x.as_f64()?;
            }
            Some(out)
        })
        .collect()
}

fn rotation_of(m: &[[f64; 4]]) -> Mat3 {
    [0, 1, 2].map(|r| [m[r][0], m[r][1], m[r][2]])
}

/// COLMAP world-to-camera (R, t) from an OpenGL camera-to-world matrix.
fn world_to_camera(c2w: &[[f64; 4]], undo: Option<&Vec<[f64; 4]>>) -> (Mat3, [f64; 3]) {
    let mut r = rotation_of(c2w);
    let mut c = [c2w[0][3], c2w[1][3], c2w[2][3]];
    if let Some(a) = undo {
        // world_ns = A·world + a  ⇒  world = Aᵀ⁻¹… A is a rotation (possibly with scale 1).
        let a_r = rotation_of(a);
        let a_t = [a[0][3], a[1][3], a[2][3]];
        let a_inv = geometry::transpose(&a_r);
        r = geometry::mat_mul(&a_inv, &r);
        c = geometry::mat_vec(&a_inv, geometry::sub(c, a_t));
    }
    // OpenGL → OpenCV camera axes: negate the camera's y and z columns.
    for row in r.iter_mut() {
        row[1] = -row[1];
        row[2] = -row[2];
    }
    let r_w2c = geometry::transpose(&r);
    let t = geometry::scale(geometry::mat_vec(&r_w2c, c), -1.0);
    (r_w2c, t)
}

fn rotation_defect(c2w: &[[f64; 4]]) -> Option<String> {
    let r = rotation_of(c2w);
    if r.iter()
        .flatten()
        .chain(&[c2w[0][3], c2w[1][3], c2w[2][3]])
        .any(|v| !v.is_finite())
    {
        return Some("matrix has non-finite entries".into());
    }
    let rtr = geometry::mat_mul(&geometry::transpose(&r), &r);
    let err = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| (rtr[i][j] - if i == j { 1.0 } else { 0.0 }).abs())
        .fold(0.0, f64::max);
    if err > 1e-3 {
        return Some(format!(
            "rotation part is not orthonormal (max |RᵀR − I| = {err:.3e})"
        ));
    }
    if geometry::determinant(&r) < 0.0 {
        return Some("rotation part is a reflection (determinant < 0)".into());
    }
    None
}

/// Writes a capture's model as transforms.json (OpenGL camera-to-world), the inverse of
/// [`read_model`]. Used by tests and conversion tools.
pub fn write_transforms(path: &Path, model: &SparseModel) -> std::io::Result<()> {
    let frames: Vec<Value> = model
        .images
        .iter()
        .map(|img| {
            let cam = &model
                .cameras
                .iter()
                .find(|c| c.camera.id == img.camera_id)
                .expect("camera")
                .camera;
            let (k, d) = cam.intrinsics();
            let r = geometry::quat_to_rotation(img.qvec);
            let c = crate::geometry::Pose {
                rotation: r,
                translation: img.tvec,
            }
            .centre();
            let mut c2w = geometry::transpose(&r);
            for row in c2w.iter_mut() {
                row[1] = -row[1];
                row[2] = -row[2];
            }
            let m: Vec<Value> = (0..3)
                .map(|i| serde_json::json!([c2w[i][0], c2w[i][1], c2w[i][2], c[i]]))
                .chain(std::iter::once(serde_json::json!([0.0, 0.0, 0.0, 1.0])))
                .collect();
            serde_json::json!({
                "file_path": format!("images/{}", img.name),
                "transform_matrix": m,
                "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy,
                "w": cam.width, "h": cam.height,
                "k1": d.k1, "k2": d.k2, "p1": d.p1, "p2": d.p2,
            })
        })
        .collect();
    let doc = serde_json::json!({ "camera_model": "OPENCV", "frames": frames });
    std::fs::write(path, serde_json::to_string_pretty(&doc).expect("json"))
}
