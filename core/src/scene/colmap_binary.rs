//! COLMAP binary model: `cameras.bin`, `images.bin`, `points3D.bin`, little-endian.
//!
//! Layout (COLMAP `reconstruction.cc`):
//! - cameras: u64 count; per camera i32 id, i32 model_id, u64 width, u64 height, f64 params[].
//! - images: u64 count; per image i32 id, f64 qvec[4], f64 tvec[3], i32 camera_id,
//!   NUL-terminated name, u64 n_points2D, per point f64 x, f64 y, i64 point3D_id (−1 = none).
//! - points3D: u64 count; per point u64 id, f64 xyz[3], u8 rgb[3], f64 error,
//!   u64 track_length, per element i32 image_id, i32 point2D_idx.

use std::path::Path;

use super::camera::{Camera, CameraModel};
use super::model::{CameraRecord, ImageRecord, Point2D, PointRecord, SparseModel, TrackElement};
use super::problem::{CaptureProblem, Location};

pub const CAMERAS: &str = "cameras.bin";
pub const IMAGES: &str = "images.bin";
pub const POINTS: &str = "points3D.bin";

/// Upper bound on any element count, to reject garbage before allocating.
const MAX_COUNT: u64 = 1 << 32;

/// Bytes of the list elements whose counts size allocations: a 2D point (x, y, point3D_id)
/// and a track element (image_id, point2D_idx). Records are pushed as they are read, so their
/// counts only need a byte each (a truncated file then names the record it ends in).
const POINT2D_BYTES: usize = 8 + 8 + 8;
const TRACK_ELEMENT_BYTES: usize = 4 + 4;

struct Reader<'a> {
    file: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    record: usize,
}

impl<'a> Reader<'a> {
    fn fail(&self, field: &str, message: impl Into<String>) -> CaptureProblem {
        CaptureProblem::Parse {
            at: Location::record(self.file, self.record),
            field: field.into(),
            message: message.into(),
        }
    }

    fn take<const N: usize>(&mut self, field: &str) -> Result<[u8; N], CaptureProblem> {
        let end = self.pos + N;
        let Some(slice) = self.bytes.get(self.pos..end) else {
            return Err(self.fail(
                field,
                format!(
                    "file is truncated at byte {} of {}",
                    self.pos,
                    self.bytes.len()
                ),
            ));
        };
        self.pos = end;
        Ok(slice.try_into().expect("length checked"))
    }

    fn u8(&mut self, field: &str) -> Result<u8, CaptureProblem> {
        Ok(self.take::<1>(field)?[0])
    }
    fn i32(&mut self, field: &str) -> Result<i32, CaptureProblem> {
        Ok(i32::from_le_bytes(self.take(field)?))
    }
    fn u64(&mut self, field: &str) -> Result<u64, CaptureProblem> {
        Ok(u64::from_le_bytes(self.take(field)?))
    }
    fn i64(&mut self, field: &str) -> Result<i64, CaptureProblem> {
        Ok(i64::from_le_bytes(self.take(field)?))
    }
    fn f64(&mut self, field: &str) -> Result<f64, CaptureProblem> {
        Ok(f64::from_le_bytes(self.take(field)?))
    }

    /// A count of elements of at least `min_size` bytes each: more than the remaining bytes
    /// hold is garbage, refused before anything is allocated from it. (Allowing one byte per
    /// element let a 70 MB images.bin reserve 2.2 GB of 2D points; found with fuzz/.)
    fn count(&mut self, field: &str, min_size: usize) -> Result<usize, CaptureProblem> {
        let n = self.u64(field)?;
        let left = self.bytes.len() - self.pos;
        if n > MAX_COUNT || (n as usize).saturating_mul(min_size) > left {
            return Err(self.fail(
                field,
                format!(
                    "count {n} exceeds the file size: {left} bytes left, {min_size} per element \
                     (file truncated?)"
                ),
            ));
        }
        Ok(n as usize)
    }

    fn id(&mut self, field: &str) -> Result<u32, CaptureProblem> {
        let v = self.i32(field)?;
        u32::try_from(v).map_err(|_| self.fail(field, format!("negative id {v}")))
    }

    fn c_string(&mut self, field: &str) -> Result<String, CaptureProblem> {
        let rest = &self.bytes[self.pos..];
        let Some(len) = rest.iter().position(|&b| b == 0) else {
            return Err(self.fail(field, "unterminated string (file truncated?)"));
        };
        let s = std::str::from_utf8(&rest[..len])
            .map_err(|_| self.fail(field, "not valid UTF-8"))?
            .to_owned();
        self.pos += len + 1;
        Ok(s)
    }

    fn finish(&self) -> Result<(), CaptureProblem> {
        if self.pos != self.bytes.len() {
            return Err(CaptureProblem::Parse {
                at: Location::file(self.file),
                field: "file".into(),
                message: format!(
                    "{} trailing bytes after the last record",
                    self.bytes.len() - self.pos
                ),
            });
        }
        Ok(())
    }
}

/// Reads a binary model from `dir`. A missing `points3D.bin` means no sparse points.
/// A structural error in a file (truncation, bad count) stops reading that file only.
pub fn read_model(dir: &Path) -> (SparseModel, Vec<CaptureProblem>) {
    let mut problems = Vec::new();
    let mut model = SparseModel::default();
    let mut run = |name: &str,
                   required: bool,
                   f: &mut dyn FnMut(&mut Reader) -> Result<(), CaptureProblem>| {
        let path = dir.join(name);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && !required => return,
            Err(e) => {
                problems.push(CaptureProblem::Parse {
                    at: Location::file(&path),
                    field: "file".into(),
                    message: format!("cannot read: {e}"),
                });
                return;
            }
        };
        let mut r = Reader {
            file: &path,
            bytes: &bytes,
            pos: 0,
            record: 0,
        };
        if let Err(p) = f(&mut r).and_then(|_| r.finish()) {
            problems.push(p);
        }
    };
    run(CAMERAS, true, &mut |r| read_cameras(r, &mut model.cameras));
    run(IMAGES, true, &mut |r| read_images(r, &mut model.images));
    run(POINTS, false, &mut |r| read_points(r, &mut model.points));
    (model, problems)
}

fn read_cameras(r: &mut Reader, out: &mut Vec<CameraRecord>) -> Result<(), CaptureProblem> {
    let n = r.count("num_cameras", 1)?;
    for i in 0..n {
        r.record = i;
        let id = r.id("CAMERA_ID")?;
        let model_id = r.i32("MODEL")?;
        let model = CameraModel::from_colmap_id(model_id)
            .ok_or_else(|| r.fail("MODEL", format!("unsupported camera model id {model_id}")))?;
        let width = r.u64("WIDTH")?;
        let height = r.u64("HEIGHT")?;
        let (Ok(width), Ok(height)) = (u32::try_from(width), u32::try_from(height)) else {
            return Err(r.fail("WIDTH", format!("absurd image size {width}x{height}")));
        };
        let params = (0..model.param_count())
            .map(|_| r.f64("PARAMS"))
            .collect::<Result<_, _>>()?;
        out.push(CameraRecord {
            camera: Camera {
                id,
                model,
                width,
                height,
                params,
            },
            at: Location::record(r.file, i),
        });
    }
    Ok(())
}

fn read_images(r: &mut Reader, out: &mut Vec<ImageRecord>) -> Result<(), CaptureProblem> {
    let n = r.count("num_reg_images", 1)?;
    for i in 0..n {
        r.record = i;
        let id = r.id("IMAGE_ID")?;
        let qvec = [r.f64("QW")?, r.f64("QX")?, r.f64("QY")?, r.f64("QZ")?];
        let tvec = [r.f64("TX")?, r.f64("TY")?, r.f64("TZ")?];
        let camera_id = r.id("CAMERA_ID")?;
        let name = r.c_string("NAME")?;
        let np = r.count("num_points2D", POINT2D_BYTES)?;
        let mut points2d = Vec::with_capacity(np);
        for _ in 0..np {
            let xy = [r.f64("POINTS2D.X")?, r.f64("POINTS2D.Y")?];
            let pid = r.i64("POINTS2D.POINT3D_ID")?;
            points2d.push(Point2D {
                xy,
                point3d_id: (pid >= 0).then_some(pid as u64),
            });
        }
        out.push(ImageRecord {
            id,
            qvec,
            tvec,
            camera_id,
            name,
            points2d,
            at: Location::record(r.file, i),
        });
    }
    Ok(())
}

fn read_points(r: &mut Reader, out: &mut Vec<PointRecord>) -> Result<(), CaptureProblem> {
    let n = r.count("num_points3D", 1)?;
    for i in 0..n {
        r.record = i;
        let id = r.u64("POINT3D_ID")?;
        let xyz = [r.f64("X")?, r.f64("Y")?, r.f64("Z")?];
        let rgb = [r.u8("R")?, r.u8("G")?, r.u8("B")?];
        let error = r.f64("ERROR")?;
        let len = r.count("track_length", TRACK_ELEMENT_BYTES)?;
        let mut track = Vec::with_capacity(len);
        for _ in 0..len {
            let image_id = r.id("TRACK.IMAGE_ID")?;
            let point2d_idx = r.id("TRACK.POINT2D_IDX")?;
            track.push(TrackElement {
                image_id,
                point2d_idx,
            });
        }
        out.push(PointRecord {
            id,
            xyz,
            rgb,
            error,
            track,
            at: Location::record(r.file, i),
        });
    }
    Ok(())
}

/// Writes a binary model in COLMAP's layout.
pub fn write_model(dir: &Path, model: &SparseModel) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut b = Vec::new();
    b.extend((model.cameras.len() as u64).to_le_bytes());
    for c in &model.cameras {
        let c = &c.camera;
        b.extend((c.id as i32).to_le_bytes());
        b.extend(c.model.colmap_id().to_le_bytes());
        b.extend((c.width as u64).to_le_bytes());
        b.extend((c.height as u64).to_le_bytes());
        c.params.iter().for_each(|p| b.extend(p.to_le_bytes()));
    }
    std::fs::write(dir.join(CAMERAS), &b)?;

    b.clear();
    b.extend((model.images.len() as u64).to_le_bytes());
    for i in &model.images {
        b.extend((i.id as i32).to_le_bytes());
        i.qvec
            .iter()
            .chain(&i.tvec)
            .for_each(|v| b.extend(v.to_le_bytes()));
        b.extend((i.camera_id as i32).to_le_bytes());
        b.extend(i.name.as_bytes());
        b.push(0);
        b.extend((i.points2d.len() as u64).to_le_bytes());
        for p in &i.points2d {
            b.extend(p.xy[0].to_le_bytes());
            b.extend(p.xy[1].to_le_bytes());
            b.extend(p.point3d_id.map_or(-1, |v| v as i64).to_le_bytes());
        }
    }
    std::fs::write(dir.join(IMAGES), &b)?;

    b.clear();
    b.extend((model.points.len() as u64).to_le_bytes());
    for p in &model.points {
        b.extend(p.id.to_le_bytes());
        p.xyz.iter().for_each(|v| b.extend(v.to_le_bytes()));
        b.extend(p.rgb);
        b.extend(p.error.to_le_bytes());
        b.extend((p.track.len() as u64).to_le_bytes());
        for t in &p.track {
            b.extend((t.image_id as i32).to_le_bytes());
            b.extend((t.point2d_idx as i32).to_le_bytes());
        }
    }
    std::fs::write(dir.join(POINTS), &b)
}
