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

/// A point cloud read back from PLY (ours or COLMAP's `fused.ply`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyPoints {
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub colors: Option<Vec<[u8; 3]>>,
}

#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{}: {message}", path.display())]
    Format {
        path: std::path::PathBuf,
        message: String,
    },
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

#[derive(Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty) => {{
                let a = b[..std::mem::size_of::<$t>()].try_into().unwrap();
                (if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16),
            Scalar::U16 => get!(u16),
            Scalar::I32 => get!(i32),
            Scalar::U32 => get!(u32),
            Scalar::F32 => get!(f32),
            Scalar::F64 => get!(f64),
        }
    }
}

struct Property {
    name: String,
    scalar: Scalar,
    /// For list properties, the count type.
    list: Option<Scalar>,
}

struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads the `vertex` element of a PLY file (ascii or binary, either endianness): x, y, z and,
/// when present, nx, ny, nz and red, green, blue. Other elements (faces) are skipped.
pub fn read_points(path: &Path) -> Result<PlyPoints, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |message: String| PlyError::Format {
        path: path.to_path_buf(),
        message,
    };
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| bad("no end_header".into()))?;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text".into()))?;
    let mut body = end + 10;
    // Skip the line ending after end_header.
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b'\n') {
        body += 1;
        if bytes[body - 1] == b'\n' {
            break;
        }
    }
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("not a PLY file".into()));
    }
    let mut format = "";
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.first().copied() {
            Some("format") => format = f.get(1).copied().unwrap_or(""),
            Some("element") => {
                let count = f
                    .get(2)
                    .and_then(|c| c.parse().ok())
                    .ok_or_else(|| bad(format!("bad element line {line:?}")))?;
                elements.push(Element {
                    name: f.get(1).unwrap_or(&"").to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element".into()))?;
                let prop = if f.get(1) == Some(&"list") {
                    let (Some(c), Some(t), Some(n)) = (
                        f.get(2).and_then(|s| Scalar::parse(s)),
                        f.get(3).and_then(|s| Scalar::parse(s)),
                        f.get(4),
                    ) else {
                        return Err(bad(format!("bad list property {line:?}")));
                    };
                    Property {
                        name: n.to_string(),
                        scalar: t,
                        list: Some(c),
                    }
                } else {
                    let (Some(t), Some(n)) = (f.get(1).and_then(|s| Scalar::parse(s)), f.get(2))
                    else {
                        return Err(bad(format!("bad property {line:?}")));
                    };
                    Property {
                        name: n.to_string(),
                        scalar: t,
                        list: None,
                    }
                };
                el.properties.push(prop);
            }
            _ => {}
        }
    }
    let little = match format {
        "binary_little_endian" => Some(true),
        "binary_big_endian" => Some(false),
        "ascii" => None,
        other => return Err(bad(format!("unsupported format {other:?}"))),
    };
    let vertex_index = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| bad("no vertex element".into()))?;
    let el = &elements[vertex_index];
    let find = |n: &str| {
        el.properties
            .iter()
            .position(|p| p.name == n && p.list.is_none())
    };
    let (Some(ix), Some(iy), Some(iz)) = (find("x"), find("y"), find("z")) else {
        return Err(bad("vertex element lacks x, y or z".into()));
    };
    let normal_idx = match (find("nx"), find("ny"), find("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let color_idx = match (find("red"), find("green"), find("blue")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let mut out = PlyPoints {
        positions: Vec::with_capacity(el.count),
        normals: normal_idx.map(|_| Vec::with_capacity(el.count)),
        colors: color_idx.map(|_| Vec::with_capacity(el.count)),
    };
    let mut values = vec![0.0f64; el.properties.len()];
    let push = |values: &[f64], out: &mut PlyPoints| {
        out.positions
            .push([values[ix] as f32, values[iy] as f32, values[iz] as f32]);
        if let (Some(n), Some(v)) = (normal_idx, out.normals.as_mut()) {
            v.push(n.map(|k| values[k] as f32));
        }
        if let (Some(c), Some(v)) = (color_idx, out.colors.as_mut()) {
            v.push(c.map(|k| values[k].clamp(0.0, 255.0) as u8));
        }
    };
    match little {
        Some(little) => {
            let mut pos = body;
            // Elements before the vertex element must be skipped in binary files.
            for e in &elements[..vertex_index] {
                for _ in 0..e.count {
                    for p in &e.properties {
                        pos = skip_binary(&bytes, pos, p, little)
                            .ok_or_else(|| bad("truncated data".into()))?;
                    }
                }
            }
            for _ in 0..el.count {
                for (k, p) in el.properties.iter().enumerate() {
                    if p.list.is_some() {
                        pos = skip_binary(&bytes, pos, p, little)
                            .ok_or_else(|| bad("truncated data".into()))?;
                        continue;
                    }
                    let b = bytes.get(pos..pos + p.scalar.size()).ok_or_else(|| {
                        bad(format!("truncated data at vertex {}", out.positions.len()))
                    })?;
                    values[k] = p.scalar.read(b, little);
                    pos += p.scalar.size();
                }
                push(&values, &mut out);
            }
        }
        None => {
            let text = std::str::from_utf8(&bytes[body..])
                .map_err(|_| bad("ascii body is not text".into()))?;
            let mut rows = text.lines().filter(|l| !l.trim().is_empty());
            for e in &elements[..vertex_index] {
                for _ in 0..e.count {
                    rows.next();
                }
            }
            for i in 0..el.count {
                let row = rows
                    .next()
                    .ok_or_else(|| bad(format!("missing vertex {i}")))?;
                let mut tokens = row.split_whitespace();
                for (k, p) in el.properties.iter().enumerate() {
                    if p.list.is_some() {
                        let n: usize = tokens
                            .next()
                            .and_then(|t| t.parse().ok())
                            .ok_or_else(|| bad(format!("vertex {i}: bad list")))?;
                        for _ in 0..n {
                            tokens.next();
                        }
                        continue;
                    }
                    values[k] = tokens
                        .next()
                        .and_then(|t| t.parse().ok())
                        .ok_or_else(|| bad(format!("vertex {i}: bad value for {}", p.name)))?;
                }
                push(&values, &mut out);
            }
        }
    }
    Ok(out)
}

fn skip_binary(bytes: &[u8], pos: usize, p: &Property, little: bool) -> Option<usize> {
    match p.list {
        None => (pos + p.scalar.size() <= bytes.len()).then_some(pos + p.scalar.size()),
        Some(c) => {
            let n = c.read(bytes.get(pos..pos + c.size())?, little) as usize;
            let end = pos + c.size() + n * p.scalar.size();
            (end <= bytes.len()).then_some(end)
        }
    }
}
