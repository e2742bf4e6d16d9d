//! PFM (Portable Float Map): `Pf` (one channel) or `PF` (three), a negative scale for
//! little-endian, rows stored bottom to top as the format defines. In memory, data is
//! row-major with the top row first and channels interleaved.

use std::io::{BufWriter, Write};
use std::path::Path;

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

/// A decoded PFM image.
#[derive(Debug, Clone, PartialEq)]
pub struct Pfm {
    pub width: u32,
    pub height: u32,
    pub channels: usize,
    /// Top row first, channels interleaved.
    pub data: Vec<f32>,
}

/// Reads a PFM file.
pub fn read_pfm(path: &Path) -> std::io::Result<Pfm> {
    let bytes = std::fs::read(path)?;
    parse_pfm(&bytes).map_err(|m| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{}: {m}", path.display()),
        )
    })
}

/// Decodes PFM bytes; the error says what is wrong.
pub fn parse_pfm(bytes: &[u8]) -> Result<Pfm, String> {
    // Header: three whitespace-separated lines (type, size, scale).
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() && pos - start < 32 {
            pos += 1;
        }
        if start == pos {
            return Err("truncated header".into());
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    pos += 1; // the single whitespace byte after the scale
    let channels = match fields[0].as_str() {
        "Pf" => 1,
        "PF" => 3,
        _ => return Err("not a PFM file".into()),
    };
    let width: u32 = fields[1].parse().map_err(|_| "bad width")?;
    let height: u32 = fields[2].parse().map_err(|_| "bad height")?;
    let scale: f32 = fields[3].parse().map_err(|_| "bad scale")?;
    let n = (width as usize)
        .checked_mul(height as usize)
        .and_then(|p| p.checked_mul(channels))
        .ok_or("image too large")?;
    let body = pos
        .checked_add(n.checked_mul(4).ok_or("image too large")?)
        .and_then(|end| bytes.get(pos..end))
        .ok_or("truncated data")?;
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
    Ok(Pfm {
        width,
        height,
        channels,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.pfm");
        let data: Vec<f32> = (0..5 * 3 * 3).map(|i| i as f32 * 0.5 - 3.0).collect();
        write_pfm(&path, 5, 3, 3, &data).unwrap();
        let p = read_pfm(&path).unwrap();
        assert_eq!((p.width, p.height, p.channels), (5, 3, 3));
        assert_eq!(p.data, data);
        let bytes = std::fs::read(&path).unwrap();
        for bad in [
            &b""[..],
            b"Pf\n",
            b"PX\n1 1\n-1\n0000",
            b"Pf\n4294967295 4294967295\n-1\n",
            &bytes[..bytes.len() - 1],
        ] {
            assert!(
                parse_pfm(bad).is_err(),
                "{:?}",
                String::from_utf8_lossy(bad)
            );
        }
    }
}
