//! Opening a capture directory: find the model, read it, and check everything before any
//! compute. All problems are collected and returned together.
//!
//! Layout: `CAPTURE/images/` (+ optional `CAPTURE/masks/`) and a COLMAP model in
//! `CAPTURE/sparse/0/` (binary preferred when both exist, as COLMAP does), `CAPTURE/sparse/`,
//! or a nerfstudio `CAPTURE/transforms.json`. A mask for image NAME is `masks/NAME` or
//! `masks/NAME.png` (COLMAP's convention).

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use super::camera::Camera;
use super::capture::{Capture, CaptureImage, SparsePoint};
use super::model::{ModelFormat, SparseModel};
use super::problem::{CaptureErrors, CaptureProblem, IdKind, Location};
use super::{colmap_binary, colmap_text, nerfstudio};
use crate::geometry::Pose;

/// Quaternions further than this from unit norm are rejected rather than silently normalised.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// A principal point more than this fraction of the image size outside the image is absurd.
const PRINCIPAL_POINT_MARGIN: f64 = 0.25;

const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "JPG"];

/// How thoroughly image files are checked when a capture is opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageCheck {
    /// Decode every image and mask fully: catches truncated files (the default).
    Decode,
    /// Read only the headers (sizes): for stages that never touch the pixels.
    Header,
}

impl Capture {
    /// Reads and validates the capture at `root`, decoding every image.
    pub fn open(root: impl AsRef<Path>) -> Result<Capture, CaptureErrors> {
        Self::open_with(root, ImageCheck::Decode)
    }

    /// [`Capture::open`] with a choice of image check.
    pub fn open_with(root: impl AsRef<Path>, check: ImageCheck) -> Result<Capture, CaptureErrors> {
        let root = root.as_ref();
        let (format, model_path) =
            locate_model(root).map_err(|p| CaptureErrors { problems: vec![p] })?;
        let (model, mut problems) = match format {
            ModelFormat::ColmapText => colmap_text::read_model(&model_path),
            ModelFormat::ColmapBinary => colmap_binary::read_model(&model_path),
            ModelFormat::Nerfstudio => nerfstudio::read_model(&model_path),
        };
        let image_root = match format {
            ModelFormat::Nerfstudio => root.to_path_buf(),
            _ => root.join("images"),
        };
        // Every record claims its file, even one rejected for another problem.
        let claimed: HashSet<PathBuf> = model
            .images
            .iter()
            .map(|i| i.name.as_str())
            .chain(
                model
                    .rejected_images
                    .iter()
                    .filter_map(|r| r.name.as_deref()),
            )
            .chain(model.masks.values().map(String::as_str))
            .map(|name| image_root.join(name))
            .collect();
        let mut capture = check_model(root, format, &model_path, &image_root, model, &mut problems);
        capture.unused_images =
            check_image_files(&capture, &image_root, &claimed, check, &mut problems);
        if problems.is_empty() {
            if !capture.unused_images.is_empty() {
                let names: Vec<String> = capture
                    .unused_images
                    .iter()
                    .take(5)
                    .map(|p| p.display().to_string())
                    .collect();
                tracing::warn!(
                    "{} image file(s) the model {} does not name are skipped (images the \
                     reconstruction left unregistered): {}{}",
                    capture.unused_images.len(),
                    capture.model_path.display(),
                    names.join(", "),
                    if capture.unused_images.len() > 5 {
                        ", …"
                    } else {
                        ""
                    }
                );
            }
            Ok(capture)
        } else {
            Err(CaptureErrors { problems })
        }
    }
}

fn locate_model(root: &Path) -> Result<(ModelFormat, PathBuf), CaptureProblem> {
    if !root.is_dir() {
        return Err(CaptureProblem::EmptyCapture {
            at: Location::file(root),
            reason: "not a directory".into(),
        });
    }
    for dir in [root.join("sparse/0"), root.join("sparse")] {
        if dir.join(colmap_binary::CAMERAS).is_file() || dir.join(colmap_binary::IMAGES).is_file() {
            return Ok((ModelFormat::ColmapBinary, dir));
        }
        if dir.join(colmap_text::CAMERAS).is_file() || dir.join(colmap_text::IMAGES).is_file() {
            return Ok((ModelFormat::ColmapText, dir));
        }
    }
    let transforms = root.join(nerfstudio::TRANSFORMS);
    if transforms.is_file() {
        return Ok((ModelFormat::Nerfstudio, transforms));
    }
    Err(CaptureProblem::EmptyCapture {
        at: Location::file(root),
        reason:
            "no COLMAP model (sparse/0/cameras.{bin,txt}, images.{bin,txt}) and no transforms.json"
                .into(),
    })
}

/// Checks ids, intrinsics, poses and tracks, and resolves them into a [`Capture`]. Records with
/// problems are left out of the capture (the problems are reported).
fn check_model(
    root: &Path,
    format: ModelFormat,
    model_path: &Path,
    image_root: &Path,
    model: SparseModel,
    problems: &mut Vec<CaptureProblem>,
) -> Capture {
    let mut cameras: Vec<Camera> = Vec::new();
    let mut camera_locations = Vec::new();
    let mut camera_index: HashMap<u32, (usize, Location)> = HashMap::new();
    for rec in model.cameras {
        if let Some((_, first)) = camera_index.get(&rec.camera.id) {
            problems.push(duplicate(&rec.at, IdKind::Camera, rec.camera.id, first));
            continue;
        }
        check_intrinsics(&rec.camera, &rec.at, problems);
        camera_index.insert(rec.camera.id, (cameras.len(), rec.at.clone()));
        camera_locations.push(rec.at);
        cameras.push(rec.camera);
    }

    let mut images: Vec<CaptureImage> = Vec::new();
    let mut image_ids: HashMap<u32, Location> = HashMap::new();
    let mut names: HashMap<String, Location> = HashMap::new();
    let mut bad_images: HashSet<u32> = model.rejected_images.iter().filter_map(|r| r.id).collect();
    for rec in &model.images {
        if let Some(first) = image_ids.get(&rec.id) {
            problems.push(duplicate(&rec.at, IdKind::Image, rec.id, first));
            continue;
        }
        image_ids.insert(rec.id, rec.at.clone());
        if let Some(first) = names.get(&rec.name) {
            problems.push(duplicate(&rec.at, IdKind::ImageName, &rec.name, first));
            continue;
        }
        names.insert(rec.name.clone(), rec.at.clone());
        if let Err(why) = crate::paths::check_relative_path(&rec.name) {
            problems.push(CaptureProblem::UnsafeImageName {
                at: rec.at.clone(),
                image_id: rec.id,
                name: rec.name.clone(),
                reason: why.to_string(),
            });
            bad_images.insert(rec.id);
            continue;
        }
        let before = problems.len();
        check_pose(rec.id, rec.qvec, rec.tvec, &rec.at, problems);
        let camera = match camera_index.get(&rec.camera_id) {
            Some((i, _)) => *i,
            None => {
                problems.push(CaptureProblem::UnknownCamera {
                    at: rec.at.clone(),
                    image_id: rec.id,
                    camera_id: rec.camera_id,
                });
                usize::MAX
            }
        };
        if problems.len() > before {
            bad_images.insert(rec.id);
            continue;
        }
        let path = image_root.join(&rec.name);
        let mask_path = match model.masks.get(&rec.id) {
            Some(mask) => match crate::paths::join_inside(image_root, mask) {
                Ok(p) => Some(p),
                Err(why) => {
                    problems.push(CaptureProblem::UnsafeImageName {
                        at: rec.at.clone(),
                        image_id: rec.id,
                        name: mask.clone(),
                        reason: why.to_string(),
                    });
                    bad_images.insert(rec.id);
                    continue;
                }
            },
            None => mask_for(root, &rec.name),
        };
        images.push(CaptureImage {
            id: rec.id,
            name: rec.name.clone(),
            path,
            mask_path,
            camera,
            pose: Pose::from_quat_translation(rec.qvec, rec.tvec),
            at: rec.at.clone(),
        });
    }
    // Kept in the model file's order, not sorted by IMAGE_ID: COLMAP's dense tools (the
    // `fused.ply.vis` of `stereo_fusion`, the workspace's depth maps) index images by their
    // position in images.bin/txt, and so do our own outputs.

    if model.images.is_empty() && model.rejected_images.is_empty() {
        problems.push(CaptureProblem::EmptyCapture {
            at: Location::file(model_path),
            reason: "the model has no images".into(),
        });
    } else if model.images.len() + model.rejected_images.len() < 2 {
        problems.push(CaptureProblem::TooFewImages {
            at: Location::file(model_path),
            count: model.images.len() + model.rejected_images.len(),
        });
    }

    let index_of: HashMap<u32, u32> = images
        .iter()
        .enumerate()
        .map(|(i, im)| (im.id, i as u32))
        .collect();
    let mut point_ids: HashMap<u64, Location> = HashMap::new();
    // Unknown image id → index of its (single) problem, so 1,000 points naming it are one line.
    let mut unknown_track_images: HashMap<u32, usize> = HashMap::new();
    let mut points = Vec::with_capacity(model.points.len());
    for rec in model.points {
        if let Some(first) = point_ids.get(&rec.id) {
            problems.push(duplicate(&rec.at, IdKind::Point3D, rec.id, first));
            continue;
        }
        point_ids.insert(rec.id, rec.at.clone());
        if rec.xyz.iter().any(|v| !v.is_finite()) {
            problems.push(CaptureProblem::Parse {
                at: rec.at.clone(),
                field: "X, Y, Z".into(),
                message: format!("point {} has non-finite coordinates {:?}", rec.id, rec.xyz),
            });
            continue;
        }
        let mut views = Vec::with_capacity(rec.track.len());
        for t in &rec.track {
            match index_of.get(&t.image_id) {
                Some(&i) => views.push(i),
                // An image that exists but was rejected already has its own problem.
                None if bad_images.contains(&t.image_id) => {}
                None => match unknown_track_images.get(&t.image_id) {
                    Some(&k) => {
                        if let CaptureProblem::TrackUnknownImage { more_points, .. } =
                            &mut problems[k]
                        {
                            *more_points += 1;
                        }
                    }
                    None => {
                        unknown_track_images.insert(t.image_id, problems.len());
                        problems.push(CaptureProblem::TrackUnknownImage {
                            at: rec.at.clone(),
                            point_id: rec.id,
                            image_id: t.image_id,
                            more_points: 0,
                        });
                    }
                },
            }
        }
        views.sort_unstable();
        views.dedup();
        points.push(SparsePoint {
            xyz: rec.xyz,
            rgb: rec.rgb,
            error: rec.error,
            views,
        });
    }

    Capture {
        root: root.to_path_buf(),
        format,
        model_path: model_path.to_path_buf(),
        cameras,
        camera_locations,
        images,
        points,
        unused_images: Vec::new(),
    }
}

fn duplicate(at: &Location, kind: IdKind, id: impl ToString, first: &Location) -> CaptureProblem {
    CaptureProblem::DuplicateId {
        at: at.clone(),
        kind,
        id: id.to_string(),
        first: first.clone(),
    }
}

fn check_intrinsics(cam: &Camera, at: &Location, problems: &mut Vec<CaptureProblem>) {
    let mut bad = |field: &'static str, message: String| {
        problems.push(CaptureProblem::BadIntrinsics {
            at: at.clone(),
            camera_id: cam.id,
            field,
            message,
        })
    };
    if cam.width == 0 || cam.height == 0 {
        bad(
            "WIDTH, HEIGHT",
            format!("image size {}x{} is empty", cam.width, cam.height),
        );
        return;
    }
    for (name, v) in cam.model.param_names().iter().zip(&cam.params) {
        if !v.is_finite() {
            bad("PARAMS", format!("parameter {name} is {v}"));
            return;
        }
    }
    let (k, _) = cam.intrinsics();
    for (field, f) in [("PARAMS (fx)", k.fx), ("PARAMS (fy)", k.fy)] {
        if f <= 0.0 {
            bad(field, format!("focal length {f} must be positive"));
        }
    }
    let (w, h) = (cam.width as f64, cam.height as f64);
    let m = PRINCIPAL_POINT_MARGIN;
    if k.cx < -m * w || k.cx > (1.0 + m) * w || k.cy < -m * h || k.cy > (1.0 + m) * h {
        bad(
            "PARAMS (cx, cy)",
            format!(
                "principal point ({}, {}) is far outside the {}x{} image",
                k.cx, k.cy, cam.width, cam.height
            ),
        );
    }
}

fn check_pose(
    id: u32,
    q: [f64; 4],
    t: [f64; 3],
    at: &Location,
    problems: &mut Vec<CaptureProblem>,
) {
    let mut bad = |field: &'static str, message: String| {
        problems.push(CaptureProblem::BadPose {
            at: at.clone(),
            image_id: id,
            field,
            message,
        })
    };
    if q.iter().any(|v| !v.is_finite()) {
        bad("QW, QX, QY, QZ", format!("quaternion {q:?} is not finite"));
    } else {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            bad(
                "QW, QX, QY, QZ",
                format!("quaternion {q:?} has norm {n:.6}, expected 1"),
            );
        }
    }
    if t.iter().any(|v| !v.is_finite()) {
        bad("TX, TY, TZ", format!("translation {t:?} is not finite"));
    }
}

fn mask_for(root: &Path, name: &str) -> Option<PathBuf> {
    let dir = root.join("masks");
    let name = name.strip_prefix("images/").unwrap_or(name);
    [dir.join(name), dir.join(format!("{name}.png"))]
        .into_iter()
        .find(|p| p.is_file())
}

/// Decodes every image (and mask) fully, so truncated files are caught now, and checks sizes;
/// then looks for image files the model does not mention. Decoding runs on all cores.
fn check_image_files(
    capture: &Capture,
    image_root: &Path,
    claimed: &HashSet<PathBuf>,
    check: ImageCheck,
    problems: &mut Vec<CaptureProblem>,
) -> Vec<PathBuf> {
    if capture.format != ModelFormat::Nerfstudio && !image_root.is_dir() {
        problems.push(CaptureProblem::EmptyCapture {
            at: Location::file(image_root),
            reason: "there is no images/ directory".into(),
        });
        return Vec::new();
    }
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(capture.images.len().max(1));
    let chunk = capture.images.len().div_ceil(threads).max(1);
    let found: Vec<Vec<CaptureProblem>> = std::thread::scope(|s| {
        let handles: Vec<_> = capture
            .images
            .chunks(chunk)
            .map(|imgs| {
                s.spawn(move || {
                    imgs.iter()
                        .flat_map(|im| check_one_image(capture, im, check))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("image check thread panicked"))
            .collect()
    });
    problems.extend(found.into_iter().flatten());

    // Image files no record names: COLMAP leaves images it could not register out of the
    // model, so these are skipped (and listed), not an error.
    let mut unused = Vec::new();
    if image_root.is_dir() {
        let scan_root = if capture.format == ModelFormat::Nerfstudio {
            image_root.join("images")
        } else {
            image_root.to_path_buf()
        };
        let mut files = Vec::new();
        list_images(&scan_root, &mut files);
        files.sort();
        for f in files {
            if !claimed.contains(&f) {
                unused.push(f);
            }
        }
    }
    unused
}

/// The largest image accepted, in megapixels: above the largest aerial survey cameras
/// (150 MP). An image's size is read from its header and checked against this limit and the
/// camera before any pixel is decoded, so a small file declaring a huge image costs nothing.
pub const MAX_IMAGE_MEGAPIXELS: u64 = 200;

fn check_one_image(capture: &Capture, im: &CaptureImage, check: ImageCheck) -> Vec<CaptureProblem> {
    let mut problems = Vec::new();
    if !im.path.is_file() {
        problems.push(CaptureProblem::MissingImageFile {
            at: im.at.clone(),
            image_id: im.id,
            path: im.path.clone(),
        });
        return problems;
    }
    let size = match header_size(&im.path) {
        Ok(s) => s,
        Err(p) => {
            problems.push(p);
            return problems;
        }
    };
    let cam = &capture.cameras[im.camera];
    // Pixels are decoded only for an image that is otherwise acceptable.
    let mut decode = check == ImageCheck::Decode;
    if size != (cam.width, cam.height) {
        problems.push(CaptureProblem::ImageSizeMismatch {
            path: im.path.clone(),
            image_size: size,
            camera_id: cam.id,
            camera_size: (cam.width, cam.height),
            camera_at: capture.camera_locations[im.camera].clone(),
        });
        decode = false;
    } else if decode && let Err(p) = decode_check(&im.path, size) {
        problems.push(p);
        decode = false;
    }
    if let Some(mask) = &im.mask_path {
        match header_size(mask) {
            Ok(m) if m != size => problems.push(CaptureProblem::MaskSizeMismatch {
                path: mask.clone(),
                mask_size: m,
                image_size: size,
            }),
            Ok(_) if decode => problems.extend(decode_check(mask, size).err()),
            Ok(_) => {}
            Err(p) => problems.push(p),
        }
    }
    problems
}

fn unreadable(path: &Path, reason: impl ToString) -> CaptureProblem {
    CaptureProblem::UnreadableImage {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

fn reader(
    path: &Path,
) -> Result<image::ImageReader<std::io::BufReader<std::fs::File>>, CaptureProblem> {
    image::ImageReader::open(path)
        .map_err(|e| unreadable(path, e))?
        .with_guessed_format()
        .map_err(|e| unreadable(path, e))
}

/// An image's size from its header, refused above [`MAX_IMAGE_MEGAPIXELS`].
fn header_size(path: &Path) -> Result<(u32, u32), CaptureProblem> {
    let size = reader(path)?
        .into_dimensions()
        .map_err(|e| unreadable(path, e))?;
    if size.0 as u64 * size.1 as u64 > MAX_IMAGE_MEGAPIXELS * 1_000_000 {
        return Err(CaptureProblem::ImageTooLarge {
            path: path.to_path_buf(),
            size,
        });
    }
    Ok(size)
}

/// A full decode (a header alone does not reveal truncation) of an image whose header said
/// `size`.
fn decode_check(path: &Path, size: (u32, u32)) -> Result<(), CaptureProblem> {
    let img = reader(path)?.decode().map_err(|e| unreadable(path, e))?;
    if (img.width(), img.height()) != size {
        return Err(unreadable(
            path,
            format!(
                "header says {}x{}, pixels are {}x{}",
                size.0,
                size.1,
                img.width(),
                img.height()
            ),
        ));
    }
    Ok(())
}

fn list_images(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            list_images(&p, out);
        } else if p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
            IMAGE_EXTENSIONS.contains(&x) || IMAGE_EXTENSIONS.contains(&x.to_lowercase().as_str())
        }) {
            out.push(p);
        }
    }
}
