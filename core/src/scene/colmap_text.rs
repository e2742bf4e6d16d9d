//! COLMAP text model: `cameras.txt`, `images.txt`, `points3D.txt` (COLMAP's doc/format.rst).
//!
//! Readers never stop at the first bad line: every malformed record becomes a
//! [`CaptureProblem::Parse`] naming the line and field, and the rest of the file is read.

use std::fmt::Write as _;
use std::path::Path;

use super::camera::{Camera, CameraModel};
use super::model::{
    CameraRecord, ImageRecord, Point2D, PointRecord, RejectedImage, SparseModel, TrackElement,
};
use super::problem::{CaptureProblem, Location};

pub const CAMERAS: &str = "cameras.txt";
pub const IMAGES: &str = "images.txt";
pub const POINTS: &str = "points3D.txt";

/// Reads a text model from `dir`. A missing `points3D.txt` means no sparse points.
pub fn read_model(dir: &Path) -> (SparseModel, Vec<CaptureProblem>) {
    let mut problems = Vec::new();
    let mut model = SparseModel::default();
    if let Some(text) = read_text(&dir.join(CAMERAS), true, &mut problems) {
        model.cameras = parse_cameras(&dir.join(CAMERAS), &text, &mut problems);
    }
    if let Some(text) = read_text(&dir.join(IMAGES), true, &mut problems) {
        (model.images, model.rejected_images) =
            parse_images(&dir.join(IMAGES), &text, &mut problems);
    }
    if let Some(text) = read_text(&dir.join(POINTS), false, &mut problems) {
        model.points = parse_points(&dir.join(POINTS), &text, &mut problems);
    }
    (model, problems)
}

fn read_text(path: &Path, required: bool, problems: &mut Vec<CaptureProblem>) -> Option<String> {
    match std::fs::read_to_string(path) {
        Ok(t) => Some(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && !required => None,
        Err(e) => {
            problems.push(CaptureProblem::Parse {
                at: Location::file(path),
                field: "file".into(),
                message: format!("cannot read: {e}"),
            });
            None
        }
    }
}

/// Non-comment lines with their 1-based line numbers. Blank lines are kept because the second
/// line of an image record (its 2D points) may legitimately be empty.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.starts_with('#'))
}

/// Pulls whitespace-separated fields off a line, naming the field when one is bad.
struct Fields<'a> {
    at: Location,
    it: std::str::SplitWhitespace<'a>,
}

impl<'a> Fields<'a> {
    fn new(file: &Path, line: usize, text: &'a str) -> Self {
        Self {
            at: Location::line(file, line),
            it: text.split_whitespace(),
        }
    }

    fn next_str(&mut self, field: &str) -> Result<&'a str, CaptureProblem> {
        self.it.next().ok_or_else(|| CaptureProblem::Parse {
            at: self.at.clone(),
            field: field.into(),
            message: "missing".into(),
        })
    }

    fn next<T: std::str::FromStr>(&mut self, field: &str) -> Result<T, CaptureProblem> {
        let s = self.next_str(field)?;
        s.parse().map_err(|_| CaptureProblem::Parse {
            at: self.at.clone(),
            field: field.into(),
            message: format!("cannot parse {s:?} as {}", std::any::type_name::<T>()),
        })
    }

    fn rest(&mut self) -> Vec<&'a str> {
        self.it.by_ref().collect()
    }
}

pub fn parse_cameras(
    file: &Path,
    text: &str,
    problems: &mut Vec<CaptureProblem>,
) -> Vec<CameraRecord> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text).filter(|(_, l)| !l.is_empty()) {
        match parse_camera_line(file, line, l) {
            Ok(c) => out.push(c),
            Err(p) => problems.push(p),
        }
    }
    out
}

fn parse_camera_line(file: &Path, line: usize, l: &str) -> Result<CameraRecord, CaptureProblem> {
    let mut f = Fields::new(file, line, l);
    let id = f.next("CAMERA_ID")?;
    let model_name = f.next_str("MODEL")?;
    let model = CameraModel::from_name(model_name).ok_or_else(|| CaptureProblem::Parse {
        at: f.at.clone(),
        field: "MODEL".into(),
        message: format!(
            "unsupported camera model {model_name:?} (supported: {})",
            CameraModel::ALL.map(|m| m.name()).join(", ")
        ),
    })?;
    let width = f.next("WIDTH")?;
    let height = f.next("HEIGHT")?;
    let names = model.param_names();
    let params = names
        .iter()
        .map(|n| f.next::<f64>(&format!("PARAMS ({n})")))
        .collect::<Result<Vec<_>, _>>()?;
    let extra = f.rest();
    if !extra.is_empty() {
        return Err(CaptureProblem::Parse {
            at: f.at,
            field: "PARAMS".into(),
            message: format!(
                "{} takes {} parameters, found {}",
                model.name(),
                names.len(),
                names.len() + extra.len()
            ),
        });
    }
    Ok(CameraRecord {
        camera: Camera {
            id,
            model,
            width,
            height,
            params,
        },
        at: Location::line(file, line),
    })
}

pub fn parse_images(
    file: &Path,
    text: &str,
    problems: &mut Vec<CaptureProblem>,
) -> (Vec<ImageRecord>, Vec<RejectedImage>) {
    let mut out = Vec::new();
    let mut rejected = Vec::new();
    let mut lines = data_lines(text).peekable();
    while let Some((line, l)) = lines.next() {
        if l.is_empty() {
            continue;
        }
        // The second line (2D points) follows directly; it may be blank or absent at EOF.
        let points_line = lines.next();
        match parse_image_lines(file, line, l, points_line) {
            Ok(i) => out.push(i),
            Err(p) => {
                problems.push(p);
                let f: Vec<&str> = l.split_whitespace().collect();
                rejected.push(RejectedImage {
                    id: f.first().and_then(|s| s.parse().ok()),
                    name: (f.len() >= 10).then(|| f[9..].join(" ")),
                });
            }
        }
    }
    (out, rejected)
}

fn parse_image_lines(
    file: &Path,
    line: usize,
    l: &str,
    points_line: Option<(usize, &str)>,
) -> Result<ImageRecord, CaptureProblem> {
    let mut f = Fields::new(file, line, l);
    let id = f.next("IMAGE_ID")?;
    let qvec = [f.next("QW")?, f.next("QX")?, f.next("QY")?, f.next("QZ")?];
    let tvec = [f.next("TX")?, f.next("TY")?, f.next("TZ")?];
    let camera_id = f.next("CAMERA_ID")?;
    // Names may contain spaces: the name is the rest of the line.
    let name = f.rest().join(" ");
    if name.is_empty() {
        return Err(CaptureProblem::Parse {
            at: f.at,
            field: "NAME".into(),
            message: "missing".into(),
        });
    }
    let mut points2d = Vec::new();
    if let Some((pline, pl)) = points_line {
        let mut pf = Fields::new(file, pline, pl);
        let tokens = pf.rest();
        if !tokens.len().is_multiple_of(3) {
            return Err(CaptureProblem::Parse {
                at: pf.at,
                field: "POINTS2D".into(),
                message: format!(
                    "{} values is not a multiple of 3 (X, Y, POINT3D_ID)",
                    tokens.len()
                ),
            });
        }
        for (k, chunk) in tokens.chunks(3).enumerate() {
            let bad = |field: &str| CaptureProblem::Parse {
                at: Location::line(file, pline),
                field: format!("POINTS2D[{k}].{field}"),
                message: format!("cannot parse {:?}", chunk.join(" ")),
            };
            let x: f64 = chunk[0].parse().map_err(|_| bad("X"))?;
            let y: f64 = chunk[1].parse().map_err(|_| bad("Y"))?;
            let pid: i64 = chunk[2].parse().map_err(|_| bad("POINT3D_ID"))?;
            points2d.push(Point2D {
                xy: [x, y],
                point3d_id: (pid >= 0).then_some(pid as u64),
            });
        }
    }
    Ok(ImageRecord {
        id,
        qvec,
        tvec,
        camera_id,
        name,
        points2d,
        at: Location::line(file, line),
    })
}

pub fn parse_points(
    file: &Path,
    text: &str,
    problems: &mut Vec<CaptureProblem>,
) -> Vec<PointRecord> {
    let mut out = Vec::new();
    for (line, l) in data_lines(text).filter(|(_, l)| !l.is_empty()) {
        match parse_point_line(file, line, l) {
            Ok(p) => out.push(p),
            Err(p) => problems.push(p),
        }
    }
    out
}

fn parse_point_line(file: &Path, line: usize, l: &str) -> Result<PointRecord, CaptureProblem> {
    let mut f = Fields::new(file, line, l);
    let id = f.next("POINT3D_ID")?;
    let xyz = [f.next("X")?, f.next("Y")?, f.next("Z")?];
    let rgb = [f.next("R")?, f.next("G")?, f.next("B")?];
    let error = f.next("ERROR")?;
    let rest = f.rest();
    if !rest.len().is_multiple_of(2) {
        return Err(CaptureProblem::Parse {
            at: f.at,
            field: "TRACK".into(),
            message: format!(
                "{} values is not a multiple of 2 (IMAGE_ID, POINT2D_IDX)",
                rest.len()
            ),
        });
    }
    let mut track = Vec::with_capacity(rest.len() / 2);
    for (k, pair) in rest.chunks(2).enumerate() {
        let (Ok(image_id), Ok(point2d_idx)) = (pair[0].parse(), pair[1].parse()) else {
            return Err(CaptureProblem::Parse {
                at: f.at,
                field: format!("TRACK[{k}]"),
                message: format!("cannot parse {:?} as IMAGE_ID POINT2D_IDX", pair.join(" ")),
            });
        };
        track.push(TrackElement {
            image_id,
            point2d_idx,
        });
    }
    Ok(PointRecord {
        id,
        xyz,
        rgb,
        error,
        track,
        at: Location::line(file, line),
    })
}

/// Writes a text model in COLMAP's layout (full float precision, so text → binary → text is
/// lossless).
pub fn write_model(dir: &Path, model: &SparseModel) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut s = String::new();
    s.push_str("# Camera list with one line of data per camera:\n");
    s.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let _ = writeln!(s, "# Number of cameras: {}", model.cameras.len());
    for c in &model.cameras {
        let c = &c.camera;
        let _ = write!(s, "{} {} {} {}", c.id, c.model.name(), c.width, c.height);
        for p in &c.params {
            let _ = write!(s, " {p:?}");
        }
        s.push('\n');
    }
    std::fs::write(dir.join(CAMERAS), &s)?;

    s.clear();
    s.push_str("# Image list with two lines of data per image:\n");
    s.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    s.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    let _ = writeln!(s, "# Number of images: {}", model.images.len());
    for i in &model.images {
        let [qw, qx, qy, qz] = i.qvec;
        let [tx, ty, tz] = i.tvec;
        let _ = writeln!(
            s,
            "{} {qw:?} {qx:?} {qy:?} {qz:?} {tx:?} {ty:?} {tz:?} {} {}",
            i.id, i.camera_id, i.name
        );
        let pts: Vec<String> = i
            .points2d
            .iter()
            .map(|p| {
                let id = p.point3d_id.map_or(-1, |v| v as i64);
                format!("{:?} {:?} {id}", p.xy[0], p.xy[1])
            })
            .collect();
        s.push_str(&pts.join(" "));
        s.push('\n');
    }
    std::fs::write(dir.join(IMAGES), &s)?;

    s.clear();
    s.push_str("# 3D point list with one line of data per point:\n");
    s.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    let _ = writeln!(s, "# Number of points: {}", model.points.len());
    for p in &model.points {
        let [x, y, z] = p.xyz;
        let [r, g, b] = p.rgb;
        let _ = write!(s, "{} {x:?} {y:?} {z:?} {r} {g} {b} {:?}", p.id, p.error);
        for t in &p.track {
            let _ = write!(s, " {} {}", t.image_id, t.point2d_idx);
        }
        s.push('\n');
    }
    std::fs::write(dir.join(POINTS), &s)
}
