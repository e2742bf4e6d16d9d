//! Per-view depth, normal and cost maps, and their files.
//!
//! Files are PFM ([`crate::formats::pfm`]): `DIR/STEM.depth.pfm`, `STEM.normal.pfm` and
//! `STEM.conf.pfm`, STEM from [`view_file_stem`]. Depth is along the optical
//! axis (camera z), 0 = no depth; normals are unit vectors in the camera frame (x right,
//! y down, z forward), facing the camera, (0, 0, 0) where there is no depth; confidence is in
//! [0, 1] (1 − cost, the aggregated NCC, clamped), 0 where there is no depth.

use std::path::{Path, PathBuf};

use crate::formats::pfm::write_pfm;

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

/// `images/0001.png` → `images_0001`: one flat file name per view for the files written per
/// view (depth maps, renders). NAME is a checked capture name, so the stem has no `/`.
pub fn view_file_stem(name: &str) -> String {
    let stem = name.rsplit_once('.').map_or(name, |(s, _)| s);
    stem.replace(['/', '\\'], "_")
}

/// `DIR/STEM.depth.pfm` for the image NAME (`STEM` = [`view_file_stem`] of it).
pub fn depth_path(dir: &Path, image_name: &str) -> PathBuf {
    dir.join(format!("{}.depth.pfm", view_file_stem(image_name)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::pfm::read_pfm;

    #[test]
    fn pfm_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = DepthMap::empty(5, 3);
        for i in 0..15 {
            m.depth[i] = i as f32 * 0.5;
            m.normal[i] = [0.0, -(i as f32) / 15.0, -1.0];
            m.cost[i] = 0.25;
        }
        m.write_pfm(dir.path(), "0001").unwrap();
        let d = read_pfm(&dir.path().join("0001.depth.pfm")).unwrap();
        assert_eq!((d.width, d.height, d.channels), (5, 3, 1));
        assert_eq!(d.data, m.depth);
        let n = read_pfm(&dir.path().join("0001.normal.pfm")).unwrap();
        assert_eq!(n.channels, 3);
        assert_eq!(n.data[3 * 7 + 1], m.normal[7][1]);
        let c = read_pfm(&dir.path().join("0001.conf.pfm")).unwrap();
        assert_eq!(c.data[4], 0.75);
        assert_eq!(c.data[0], 0.0, "no depth, no confidence");
    }

    #[test]
    fn file_stems_are_flat() {
        assert_eq!(view_file_stem("images/0001.png"), "images_0001");
        assert_eq!(view_file_stem("a.b.jpg"), "a.b");
        assert_eq!(view_file_stem("noext"), "noext");
    }
}
