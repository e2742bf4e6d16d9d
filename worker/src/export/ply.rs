//! Fused point clouds as binary PLY, with COLMAP's visibility sidecar.
//!
//! - `fused.ply`: `binary_little_endian 1.0`, one `vertex` element with
//!   `float x y z nx ny nz` and `uchar red green blue` (the layout COLMAP writes and reads).
//! - `fused.ply.vis`: COLMAP's format: u64 point count, then per point a u32 count followed by
//!   that many u32 image indices (0-based positions of the images in the model), little-endian.
//! - `fused.ply.conf`: u64 point count, then one f32 confidence in [0, 1] per point.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::mvs::fusion::PointCloud;

pub fn write_fused(path: &Path, cloud: &PointCloud) -> std::io::Result<()> {
    let mut f = BufWriter::new(std::fs::File::create(path)?);
    write!(
        f,
        "ply\nformat binary_little_endian 1.0\ncomment written by comvs\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        cloud.len()
    )?;
    for i in 0..cloud.len() {
        for v in cloud.positions[i].iter().chain(&cloud.normals[i]) {
            f.write_all(&v.to_le_bytes())?;
        }
        f.write_all(&cloud.colors[i])?;
    }
    f.flush()?;

    let mut vis = BufWriter::new(std::fs::File::create(path.with_extension("ply.vis"))?);
    vis.write_all(&(cloud.len() as u64).to_le_bytes())?;
    for v in &cloud.visibility {
        vis.write_all(&(v.len() as u32).to_le_bytes())?;
        for i in v {
            vis.write_all(&i.to_le_bytes())?;
        }
    }
    vis.flush()?;

    let mut conf = BufWriter::new(std::fs::File::create(path.with_extension("ply.conf"))?);
    conf.write_all(&(cloud.len() as u64).to_le_bytes())?;
    for c in &cloud.confidence {
        conf.write_all(&c.to_le_bytes())?;
    }
    conf.flush()
}

/// Reads a visibility sidecar back (tests and tools).
pub fn read_visibility(path: &Path) -> std::io::Result<Vec<Vec<u32>>> {
    let b = std::fs::read(path)?;
    let bad = || {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: truncated", path.display()),
        )
    };
    let u64_at = |o: usize| {
        b.get(o..o + 8)
            .map(|s| u64::from_le_bytes(s.try_into().unwrap()))
            .ok_or_else(bad)
    };
    let u32_at = |o: usize| {
        b.get(o..o + 4)
            .map(|s| u32::from_le_bytes(s.try_into().unwrap()))
            .ok_or_else(bad)
    };
    let n = u64_at(0)? as usize;
    let mut pos = 8;
    let mut out = Vec::with_capacity(n.min(b.len() / 4));
    for _ in 0..n {
        let k = u32_at(pos)? as usize;
        pos += 4;
        let mut v = Vec::with_capacity(k);
        for _ in 0..k {
            v.push(u32_at(pos)?);
            pos += 4;
        }
        out.push(v);
    }
    Ok(out)
}
