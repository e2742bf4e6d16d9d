//! nerfstudio / instant-ngp `transforms.json`, converted to the COLMAP conventions used
//! everywhere else.
//!
//! Conventions: each frame's `transform_matrix` is camera-to-world with OpenGL camera axes
//! (x right, y up, z backwards). We flip the camera's y and z axes to get COLMAP's (x right,
//! y down, z forward) and invert to world-to-camera. When the file has `applied_transform`
//! (nerfstudio's `ns-process-data` writes it when it re-axes a COLMAP world), we undo it, so
//! the world frame is the original one and ground truth in that frame lines up.
//!
//! Intrinsics are read at the top level and may be overridden per frame: `fl_x`, `fl_y`
//! (default `fl_x`), or instead `camera_angle_x` / `camera_angle_y` (instant-ngp, Blender
//! synthetic sets: f = ½·w / tan(½·angle)); `cx`, `cy` (default the image centre); `w`, `h`
//! (integers, or floats with an integral value; when absent, the image file's size);
//! `k1, k2, k3, p1, p2` (perspective) or `k1..k4` (`OPENCV_FISHEYE`). `camera_model` is
//! `OPENCV` (the default), `PINHOLE`, `SIMPLE_PINHOLE` or `OPENCV_FISHEYE`; as in nerfstudio,
//! the perspective models all honour the distortion keys (a non-zero `k3` makes the camera
//! COLMAP's FULL_OPENCV). A frame's `file_path` without an extension (Blender sets) means
//! `.png`; its `mask_path`, when given, is its mask. The file has no sparse points; view
//! selection then falls back to frustum overlap.

use std::path::Path;

use serde_json::Value;

use super::camera::{Camera, CameraModel};
use super::model::{CameraRecord, ImageRecord, RejectedImage, SparseModel};
use super::problem::{CaptureProblem, Location};
use crate::geometry::{self, Mat3};

pub const TRANSFORMS: &str = "transforms.json";

/// The camera models transforms.json may name.
const MODELS: [&str; 4] = ["OPENCV", "PINHOLE", "SIMPLE_PINHOLE", "OPENCV_FISHEYE"];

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
    if let Some(name) = root.get("camera_model")
        && !name.as_str().is_some_and(|n| MODELS.contains(&n))
    {
        problems.push(parse_problem(
            path,
            "camera_model",
            format!(
                "unsupported camera model {name} (supported: {})",
                MODELS.join(", ")
            ),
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

    let dir = path.parent().unwrap_or(Path::new("."));
    // A problem with a top-level key is reported once, not once per frame.
    let mut top_level_reported: Vec<String> = Vec::new();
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
        let name = image_name(dir, file_path);
        let reject = |model: &mut SparseModel| {
            // Still claims its file, so the image is not reported a second time.
            model.rejected_images.push(RejectedImage {
                id: Some(i as u32 + 1),
                name: Some(name.clone()),
            });
        };
        if let Some(mask) = frame.get("mask_path") {
            match mask.as_str() {
                Some(m) => {
                    model
                        .masks
                        .insert(i as u32 + 1, m.trim_start_matches("./").to_owned());
                }
                None => {
                    problems.push(parse_problem(path, field("mask_path"), "not a string"));
                    reject(&mut model);
                    continue;
                }
            }
        }
        // Only a name that stays inside the capture is looked at on disk (an absolute or
        // climbing one is refused by validation, and must not probe the host meanwhile).
        let inside = crate::paths::check_relative_path(&name).is_ok();
        let camera = match frame_camera(&root, frame, i, || {
            inside
                .then(|| image::image_dimensions(dir.join(&name)).ok())
                .flatten()
        }) {
            Ok(c) => c,
            Err(e) => {
                if !e.top_level {
                    problems.push(parse_problem(path, e.field, e.message));
                } else if !top_level_reported.contains(&e.field) {
                    top_level_reported.push(e.field.clone());
                    problems.push(parse_problem(
                        path,
                        e.field,
                        format!("{} (first seen at frames[{i}])", e.message),
                    ));
                }
                reject(&mut model);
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
            name,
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

/// The image a frame's `file_path` names, relative to the transforms.json directory: `./`
/// dropped; without an extension (Blender synthetic sets write `./train/r_0`), `.png`.
fn image_name(dir: &Path, file_path: &str) -> String {
    let name = file_path.trim_start_matches("./").to_owned();
    if Path::new(&name).extension().is_none()
        && crate::paths::check_relative_path(&name).is_ok()
        && !dir.join(&name).is_file()
    {
        return format!("{name}.png");
    }
    name
}

/// Why a frame's camera could not be read; `top_level` when the key came from the top
/// level (the same problem for every frame).
struct CameraError {
    field: String,
    message: String,
    top_level: bool,
}

/// The camera of frame `i`: per-frame keys override the top-level ones. `image_size` reads
/// the image file's size, for files that give neither `w`/`h`.
fn frame_camera(
    root: &Value,
    frame: &Value,
    i: usize,
    image_size: impl FnOnce() -> Option<(u32, u32)>,
) -> Result<Camera, CameraError> {
    // The value of a key and the field name to report it under.
    let get = |key: &str| match frame.get(key) {
        Some(v) => Some((v, format!("frames[{i}].{key}"), false)),
        None => root.get(key).map(|v| (v, key.to_owned(), true)),
    };
    let error = |field: String, top_level: bool, message: &str| CameraError {
        field,
        message: message.to_owned(),
        top_level,
    };
    let number = |key: &str| -> Result<Option<f64>, CameraError> {
        match get(key) {
            None => Ok(None),
            Some((v, field, top)) => match v.as_f64() {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(error(field, top, "not a finite number")),
            },
        }
    };
    let size = |key: &str| -> Result<Option<u32>, CameraError> {
        match get(key) {
            None => Ok(None),
            Some((v, field, top)) => match v.as_f64() {
                // ns-process-data and many scripts write 4032.0.
                Some(x) if x >= 1.0 && x.fract() == 0.0 && x <= u32::MAX as f64 => {
                    Ok(Some(x as u32))
                }
                _ => Err(error(field, top, "not a positive integer")),
            },
        }
    };
    let model_name = match get("camera_model") {
        // instant-ngp's colmap2nerf.py writes no camera_model, and `is_fisheye: true` for
        // COLMAP's fisheye models (their k1..k4 are the equidistant terms).
        None => match get("is_fisheye") {
            Some((Value::Bool(true), _, _)) => "OPENCV_FISHEYE",
            Some((Value::Bool(_), _, _)) | None => "OPENCV",
            Some((_, field, top)) => return Err(error(field, top, "not true or false")),
        },
        Some((v, field, top)) => match v.as_str().filter(|n| MODELS.contains(n)) {
            Some(n) => n,
            None => {
                return Err(error(
                    field,
                    top,
                    &format!(
                        "unsupported camera model {v} (supported: {})",
                        MODELS.join(", ")
                    ),
                ));
            }
        },
    };
    let (width, height) = match (size("w")?, size("h")?) {
        (Some(w), Some(h)) => (w, h),
        (None, None) => image_size().ok_or_else(|| {
            error(
                "w".into(),
                true,
                "missing, and the image's size cannot be read from its file",
            )
        })?,
        (None, Some(_)) => return Err(error("w".into(), true, "missing (h is given)")),
        (Some(_), None) => return Err(error("h".into(), true, "missing (w is given)")),
    };
    let from_angle = |key: &str, extent: u32| -> Result<Option<f64>, CameraError> {
        match number(key)? {
            None => Ok(None),
            Some(a) if a > 0.0 && a < std::f64::consts::PI => {
                Ok(Some(0.5 * extent as f64 / (0.5 * a).tan()))
            }
            Some(_) => {
                let (_, field, top) = get(key).expect("present");
                Err(error(field, top, "not an angle in (0, π) radians"))
            }
        }
    };
    let fx = match number("fl_x")? {
        Some(f) => f,
        None => from_angle("camera_angle_x", width)?
            .ok_or_else(|| error("fl_x".into(), true, "missing (and no camera_angle_x)"))?,
    };
    let fy = match number("fl_y")? {
        Some(f) => f,
        None => from_angle("camera_angle_y", height)?.unwrap_or(fx),
    };
    let cx = number("cx")?.unwrap_or(width as f64 / 2.0);
    let cy = number("cy")?.unwrap_or(height as f64 / 2.0);
    let [k1, k2, k3, k4, p1, p2] =
        ["k1", "k2", "k3", "k4", "p1", "p2"].map(|k| number(k).map(|v| v.unwrap_or(0.0)));
    let (k1, k2, k3, k4, p1, p2) = (k1?, k2?, k3?, k4?, p1?, p2?);
    let (model, params) = if model_name == "OPENCV_FISHEYE" {
        if p1 != 0.0 || p2 != 0.0 {
            let (_, field, top) = get(if p1 != 0.0 { "p1" } else { "p2" }).expect("present");
            return Err(error(
                field,
                top,
                "the fisheye model has no tangential terms",
            ));
        }
        (
            CameraModel::OpencvFisheye,
            vec![fx, fy, cx, cy, k1, k2, k3, k4],
        )
    } else if k4 != 0.0 {
        let (_, field, top) = get("k4").expect("present");
        return Err(error(
            field,
            top,
            "k4 (an r⁸ radial term) is only supported with camera_model OPENCV_FISHEYE",
        ));
    } else if k3 != 0.0 {
        (
            CameraModel::FullOpencv,
            vec![fx, fy, cx, cy, k1, k2, p1, p2, k3, 0.0, 0.0, 0.0],
        )
    } else if [k1, k2, p1, p2].iter().any(|&v| v != 0.0) {
        (CameraModel::Opencv, vec![fx, fy, cx, cy, k1, k2, p1, p2])
    } else {
        (CameraModel::Pinhole, vec![fx, fy, cx, cy])
    };
    Ok(Camera {
        id: 0,
        model,
        width,
        height,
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
                "k1": d.k1, "k2": d.k2, "k3": d.k3, "p1": d.p1, "p2": d.p2,
            })
        })
        .collect();
    let doc = serde_json::json!({ "camera_model": "OPENCV", "frames": frames });
    std::fs::write(path, serde_json::to_string_pretty(&doc).expect("json"))
}
