//! Point clouds with per-point visibility, and their files:
//!
//! - `NAME.ply`: `binary_little_endian 1.0`, one `vertex` element with `float x y z nx ny nz`
//!   and `uchar red green blue` (the layout COLMAP writes and reads). Reading accepts any PLY
//!   with x, y, z; normals and colours are read when present.
//! - `NAME.ply.vis`: COLMAP's format: u64 point count, then per point a u32 count followed by
//!   that many u32 image indices (0-based positions of the images in the model), little-endian.
//! - `NAME.ply.conf`: u64 point count, then one f32 confidence in [0, 1] per point.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::formats::ply::{self, HeaderElement, PlyError, PlyFile};

/// A point cloud, struct-of-arrays. `positions` always has one entry per point; each other
/// attribute either has one entry per point or is empty (not known, e.g. a PLY without
/// normals, or no visibility sidecar).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub colors: Vec<[u8; 3]>,
    pub confidence: Vec<f32>,
    /// Views (capture image indices, in model order) seeing each point, sorted.
    pub visibility: Vec<Vec<u32>>,
}

/// `NAME.ply` → `NAME.ply.vis` (COLMAP's naming).
pub fn visibility_path(points: &Path) -> PathBuf {
    sidecar(points, "vis")
}

/// `NAME.ply` → `NAME.ply.conf`.
pub fn confidence_path(points: &Path) -> PathBuf {
    sidecar(points, "conf")
}

fn sidecar(points: &Path, ext: &str) -> PathBuf {
    let mut s = points.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

const FUSED_PROPERTIES: [&str; 9] = [
    "float x",
    "float y",
    "float z",
    "float nx",
    "float ny",
    "float nz",
    "uchar red",
    "uchar green",
    "uchar blue",
];

impl PointCloud {
    /// Adds `other`'s points after these.
    pub fn append(&mut self, mut other: PointCloud) {
        self.positions.append(&mut other.positions);
        self.normals.append(&mut other.normals);
        self.colors.append(&mut other.colors);
        self.confidence.append(&mut other.confidence);
        self.visibility.append(&mut other.visibility);
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Writes `path` (PLY with normals and colours) and its `.vis` and `.conf` sidecars. Every
    /// attribute must be present.
    pub fn write_fused(&self, path: &Path) -> std::io::Result<()> {
        let n = self.len();
        assert!(
            self.normals.len() == n
                && self.colors.len() == n
                && self.confidence.len() == n
                && self.visibility.len() == n,
            "a fused cloud has every attribute"
        );
        let mut f = BufWriter::new(std::fs::File::create(path)?);
        ply::write_binary_header(
            &mut f,
            Some(ply::COMMENT),
            &[HeaderElement {
                name: "vertex",
                count: n,
                properties: &FUSED_PROPERTIES,
            }],
        )?;
        for i in 0..n {
            for v in self.positions[i].iter().chain(&self.normals[i]) {
                f.write_all(&v.to_le_bytes())?;
            }
            f.write_all(&self.colors[i])?;
        }
        f.flush()?;

        let mut vis = BufWriter::new(std::fs::File::create(visibility_path(path))?);
        vis.write_all(&(n as u64).to_le_bytes())?;
        for v in &self.visibility {
            vis.write_all(&(v.len() as u32).to_le_bytes())?;
            for i in v {
                vis.write_all(&i.to_le_bytes())?;
            }
        }
        vis.flush()?;

        let mut conf = BufWriter::new(std::fs::File::create(confidence_path(path))?);
        conf.write_all(&(n as u64).to_le_bytes())?;
        for c in &self.confidence {
            conf.write_all(&c.to_le_bytes())?;
        }
        conf.flush()
    }

    /// Reads the `vertex` element of a PLY (ours or COLMAP's `fused.ply`, any encoding):
    /// x, y, z and, when present, nx, ny, nz and red, green, blue. Sidecars are not read.
    pub fn read_ply(path: &Path) -> Result<Self, PlyError> {
        let file = PlyFile::read(path)?;
        let el = file
            .element("vertex")
            .ok_or_else(|| PlyError::format(path, "no vertex element"))?;
        let xyz = el
            .scalars(["x", "y", "z"])
            .ok_or_else(|| PlyError::format(path, "vertex element lacks x, y or z"))?;
        let nxyz = el.scalars(["nx", "ny", "nz"]);
        let rgb = el.scalars(["red", "green", "blue"]);
        let mut cloud = PointCloud {
            positions: Vec::with_capacity(el.count),
            normals: Vec::with_capacity(if nxyz.is_some() { el.count } else { 0 }),
            colors: Vec::with_capacity(if rgb.is_some() { el.count } else { 0 }),
            ..Default::default()
        };
        file.rows("vertex", |_, r| {
            let v = &r.values;
            cloud.positions.push(xyz.map(|k| v[k] as f32));
            if let Some(n) = nxyz {
                cloud.normals.push(n.map(|k| v[k] as f32));
            }
            if let Some(c) = rgb {
                cloud.colors.push(c.map(|k| v[k].clamp(0.0, 255.0) as u8));
            }
            Ok(())
        })?;
        Ok(cloud)
    }
}

fn truncated(path: &Path) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("{}: truncated", path.display()),
    )
}

/// Reads a visibility sidecar (COLMAP's `fused.ply.vis` format).
pub fn read_visibility(path: &Path) -> std::io::Result<Vec<Vec<u32>>> {
    let b = std::fs::read(path)?;
    parse_visibility(&b).ok_or_else(|| truncated(path))
}

/// Decodes visibility bytes; None when they are truncated or inconsistent.
pub fn parse_visibility(b: &[u8]) -> Option<Vec<Vec<u32>>> {
    let u32_at = |o: usize| {
        b.get(o..o.checked_add(4)?)
            .map(|s| u32::from_le_bytes(s.try_into().unwrap()))
    };
    let n = u64::from_le_bytes(b.get(0..8)?.try_into().unwrap());
    // Every point takes at least 4 bytes: a count the file cannot hold is not allocated.
    if n > (b.len() as u64 - 8) / 4 {
        return None;
    }
    let mut pos = 8;
    let mut out = Vec::with_capacity(n as usize);
    for _ in 0..n {
        let k = u32_at(pos)? as usize;
        pos += 4;
        let end = pos.checked_add(k.checked_mul(4)?)?;
        let list = b.get(pos..end)?;
        out.push(
            list.chunks_exact(4)
                .map(|s| u32::from_le_bytes(s.try_into().unwrap()))
                .collect(),
        );
        pos = end;
    }
    Some(out)
}

/// Reads a confidence sidecar (`fused.ply.conf`).
pub fn read_confidence(path: &Path) -> std::io::Result<Vec<f32>> {
    let b = std::fs::read(path)?;
    let n = b
        .get(0..8)
        .map(|s| u64::from_le_bytes(s.try_into().unwrap()))
        .ok_or_else(|| truncated(path))?;
    if n.checked_mul(4).and_then(|x| x.checked_add(8)) != Some(b.len() as u64) {
        return Err(truncated(path));
    }
    Ok(b[8..]
        .chunks_exact(4)
        .map(|s| f32::from_le_bytes(s.try_into().unwrap()))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_files_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fused.ply");
        let cloud = PointCloud {
            positions: vec![[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0]],
            normals: vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
            colors: vec![[1, 2, 3], [250, 0, 9]],
            confidence: vec![0.5, 1.0],
            visibility: vec![vec![0, 3], vec![]],
        };
        cloud.write_fused(&path).unwrap();
        assert_eq!(visibility_path(&path), dir.path().join("fused.ply.vis"));
        let mut back = PointCloud::read_ply(&path).unwrap();
        back.visibility = read_visibility(&visibility_path(&path)).unwrap();
        back.confidence = read_confidence(&confidence_path(&path)).unwrap();
        assert_eq!(back, cloud);
    }

    #[test]
    fn bad_sidecars_are_errors() {
        for bad in [
            &b""[..],
            &[1, 0, 0, 0, 0, 0, 0, 0],
            &[255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 0],
            &[1, 0, 0, 0, 0, 0, 0, 0, 255, 255, 255, 255],
        ] {
            assert!(parse_visibility(bad).is_none(), "{bad:?}");
        }
        assert_eq!(
            parse_visibility(&[1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 7, 0, 0, 0]),
            Some(vec![vec![7]])
        );
    }
}
