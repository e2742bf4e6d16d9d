//! Per-view depth, normal and cost maps, and their files.
//!
//! Files are PFM (Portable Float Map): `Pf` (one channel) or `PF` (three), a negative scale for
//! little-endian, rows stored bottom to top as the format defines. Depth is along the optical
//! axis (camera z), 0 = no depth; normals are unit vectors in the camera frame (x right,
//! y down, z forward), facing the camera, (0, 0, 0) where there is no depth; confidence is in
//! [0, 1] (1 − cost, the aggregated NCC, clamped), 0 where there is no depth.

use std::io::{BufWriter, Read, Write};
use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    /// Camera-z depth per pixel, row-major; 0 = invalid.
    pub depth: Vec<f32>,
    /// Camera-frame unit normal per pixel.
    pub normal: Vec<[f32; 3]>,
    /// Aggregated matching cost 1 − NCC (plus the geometric term in geometric passes).
    pub cost: Vec<f32>,
}

impl DepthMap {
    pub fn empty(width: u32, height: u32) -> Self {
        let n = (width * height) as usize;
        Self {
            width,
            height,
            depth: vec![0.0; n],
            normal: vec![[0.0; 3]; n],
            cost: vec![2.0; n],
        }
    }

    pub fn len(&self) -> usize {
        self.depth.len()
    }

    pub fn is_empty(&self) -> bool {
        self.depth.is_empty()
    }

    pub fn is_valid(&self, i: usize) -> bool {
        self.depth[i] > 0.0
    }

    pub fn valid_count(&self) -> usize {
        self.depth.iter().filter(|&&d| d > 0.0).count()
    }

    /// Marks pixel `i` invalid.
    pub fn invalidate(&mut self, i: usize) {
        self.depth[i] = 0.0;
        self.normal[i] = [0.0; 3];
    }

    /// Confidence in [0, 1] per pixel: 1 − cost clamped, 0 where invalid.
    pub fn confidence(&self) -> Vec<f32> {
        self.depth
            .iter()
            .zip(&self.cost)
            .map(|(&d, &c)| {
                if d > 0.0 {
                    (1.0 - c).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Writes `STEM.depth.pfm`, `STEM.normal.pfm` and `STEM.conf.pfm` in `dir`.
    pub fn write_pfm(&self, dir: &Path, stem: &str) -> std::io::Result<()> {
        write_pfm(
            &dir.join(format!("{stem}.depth.pfm")),
            self.width,
            self.height,
            1,
            &self.depth,
        )?;
        let flat: Vec<f32> = self.normal.iter().flatten().copied().collect();
        write_pfm(
            &dir.join(format!("{stem}.normal.pfm")),
            self.width,
            self.height,
            3,
            &flat,
        )?;
        write_pfm(
            &dir.join(format!("{stem}.conf.pfm")),
            self.width,
            self.height,
            1,
            &self.confidence(),
        )
    }
}

/// Writes a PFM with `channels` (1 or 3) interleaved values per pixel, top row first in `data`.
pub fn write_pfm(
    path: &Path,
    width: u32,
    height: u32,
    channels: usize,
    data: &[f32],
) -> std::io::Result<()> {
    assert!(channels == 1 || channels == 3);
    assert_eq!(data.len(), width as usize * height as usize * channels);
    let mut f = BufWriter::new(std::fs::File::create(path)?);
    write!(
        f,
        "{}\n{width} {height}\n-1.0\n",
        if channels == 3 { "PF" } else { "Pf" }
    )?;
    let row = width as usize * channels;
    for y in (0..height as usize).rev() {
        for v in &data[y * row..(y + 1) * row] {
            f.write_all(&v.to_le_bytes())?;
        }
    }
    f.flush()
}

/// Reads a PFM: (width, height, channels, data with the top row first).
pub fn read_pfm(path: &Path) -> std::io::Result<(u32, u32, usize, Vec<f32>)> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.read_to_end(&mut bytes)?;
    let bad = |m: &str| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: {m}", path.display()),
        )
    };
    // Header: three whitespace-separated lines.
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("truncated header"));
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // the single whitespace byte after the scale
    let channels = match fields[0].as_str() {
        "Pf" => 1,
        "PF" => 3,
        _ => return Err(bad("not a PFM file")),
    };
    let width: u32 = fields[1].parse().map_err(|_| bad("bad width"))?;
    let height: u32 = fields[2].parse().map_err(|_| bad("bad height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("bad scale"))?;
    let n = width as usize * height as usize * channels;
    let body = bytes
        .get(pos..pos + 4 * n)
        .ok_or_else(|| bad("truncated data"))?;
    let mut data = vec![0.0f32; n];
    let row = width as usize * channels;
    for (k, chunk) in body.chunks_exact(4).enumerate() {
        let raw = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let v = if scale < 0.0 {
            f32::from_le_bytes(raw)
        } else {
            f32::from_be_bytes(raw)
        };
        let (y, x) = (k / row, k % row);
        data[(height as usize - 1 - y) * row + x] = v;
    }
    Ok((width, height, channels, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trip() {
        let dir = std::env::temp_dir().join(format!("comvs-pfm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut m = DepthMap::empty(5, 3);
        for i in 0..15 {
            m.depth[i] = i as f32 * 0.5;
            m.normal[i] = [0.0, -(i as f32) / 15.0, -1.0];
            m.cost[i] = 0.25;
        }
        m.write_pfm(&dir, "0001").unwrap();
        let (w, h, c, d) = read_pfm(&dir.join("0001.depth.pfm")).unwrap();
        assert_eq!((w, h, c), (5, 3, 1));
        assert_eq!(d, m.depth);
        let (_, _, c, n) = read_pfm(&dir.join("0001.normal.pfm")).unwrap();
        assert_eq!(c, 3);
        assert_eq!(n[3 * 7 + 1], m.normal[7][1]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
