//! Gaussian state: one flat `f32` record per Gaussian with an explicit stride, the same layout
//! on the CPU, on the GPU and for gradients and optimiser moments; and the standard 3DGS PLY
//! layout (x y z, nx ny nz, f_dc_*, f_rest_*, opacity, scale_*, rot_*) for import and export.

use std::io::Write;
use std::path::Path;

use comvs_core::formats::ply::{self, HeaderElement, PlyError, PlyFile};

use crate::gpu::{Gpu, GpuBuffer, GpuError};

/// Offsets inside one record: mean (3), rotation quaternion w x y z (4), log-scale (3),
/// opacity logit (1), then `sh_coeffs` RGB triples, coefficient-major (WGSL `SH_OFFSET`).
pub const MEAN: usize = 0;
pub const ROTATION: usize = 3;
pub const LOG_SCALE: usize = 7;
pub const OPACITY: usize = 10;
pub const SH: usize = 11;

/// The opacity logit a record stores for opacity `p` (0 < p < 1).
pub fn opacity_logit(p: f32) -> f32 {
    (p / (1.0 - p)).ln()
}

/// The opacity of a stored logit (the sigmoid).
pub fn opacity_of(logit: f32) -> f32 {
    1.0 / (1.0 + (-logit).exp())
}

/// C0 of the real SH basis: colour = C0·f_dc + 0.5.
pub const SH_C0: f64 = 0.282_094_791_773_878_14;

#[derive(Debug, Clone, PartialEq)]
pub struct Gaussians {
    pub sh_degree: u32,
    /// `len() * stride()` values.
    pub data: Vec<f32>,
}

pub fn sh_coeffs(degree: u32) -> usize {
    ((degree + 1) * (degree + 1)) as usize
}

pub fn stride(sh_degree: u32) -> usize {
    SH + 3 * sh_coeffs(sh_degree)
}

impl Gaussians {
    pub fn new(sh_degree: u32) -> Self {
        assert!(sh_degree <= 3, "SH degree is at most 3");
        Self {
            sh_degree,
            data: Vec::new(),
        }
    }

    pub fn stride(&self) -> usize {
        stride(self.sh_degree)
    }

    pub fn sh_coeffs(&self) -> usize {
        sh_coeffs(self.sh_degree)
    }

    pub fn len(&self) -> usize {
        self.data.len() / self.stride()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn record(&self, i: usize) -> &[f32] {
        &self.data[i * self.stride()..(i + 1) * self.stride()]
    }

    pub fn record_mut(&mut self, i: usize) -> &mut [f32] {
        let s = self.stride();
        &mut self.data[i * s..(i + 1) * s]
    }

    /// Appends one Gaussian; `rgb` sets the DC term (higher SH terms start at 0).
    pub fn push(
        &mut self,
        mean: [f32; 3],
        rotation: [f32; 4],
        log_scale: [f32; 3],
        opacity_logit: f32,
        rgb: [f32; 3],
    ) {
        let mut r = vec![0.0f32; self.stride()];
        r[MEAN..MEAN + 3].copy_from_slice(&mean);
        r[ROTATION..ROTATION + 4].copy_from_slice(&rotation);
        r[LOG_SCALE..LOG_SCALE + 3].copy_from_slice(&log_scale);
        r[OPACITY] = opacity_logit;
        for c in 0..3 {
            r[SH + c] = ((rgb[c] as f64 - 0.5) / SH_C0) as f32;
        }
        self.data.extend_from_slice(&r);
    }

    pub fn upload(&self, gpu: &Gpu) -> Result<GpuGaussians, GpuError> {
        Ok(GpuGaussians {
            buffer: gpu.upload_large("gaussians", &self.data)?,
            len: self.len() as u32,
            sh_degree: self.sh_degree,
        })
    }

    fn ply_properties(&self) -> Vec<String> {
        let mut p: Vec<String> = ["x", "y", "z", "nx", "ny", "nz"].map(String::from).into();
        p.extend((0..3).map(|c| format!("f_dc_{c}")));
        p.extend((0..3 * (self.sh_coeffs() - 1)).map(|c| format!("f_rest_{c}")));
        p.push("opacity".into());
        p.extend((0..3).map(|c| format!("scale_{c}")));
        p.extend((0..4).map(|c| format!("rot_{c}")));
        p
    }

    /// Writes the 3DGS PLY (binary little-endian). f_rest is channel-major (all red
    /// coefficients, then green, then blue), as the reference viewers expect.
    pub fn write_ply(&self, path: &Path) -> std::io::Result<()> {
        let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
        let properties: Vec<String> = self
            .ply_properties()
            .iter()
            .map(|p| format!("float {p}"))
            .collect();
        let properties: Vec<&str> = properties.iter().map(String::as_str).collect();
        ply::write_binary_header(
            &mut out,
            None,
            &[HeaderElement {
                name: "vertex",
                count: self.len(),
                properties: &properties,
            }],
        )?;
        let k = self.sh_coeffs();
        for i in 0..self.len() {
            let r = self.record(i);
            let mut row: Vec<f32> = r[MEAN..MEAN + 3].to_vec();
            row.extend([0.0; 3]);
            row.extend(&r[SH..SH + 3]);
            for c in 0..3 {
                row.extend((1..k).map(|j| r[SH + 3 * j + c]));
            }
            row.push(r[OPACITY]);
            row.extend(&r[LOG_SCALE..LOG_SCALE + 3]);
            row.extend(&r[ROTATION..ROTATION + 4]);
            out.write_all(bytemuck::cast_slice(&row))?;
        }
        out.flush()
    }

    /// Reads a 3DGS PLY (any encoding the PLY reader takes); the SH degree follows from the
    /// number of f_rest properties, and normals, if present, are ignored.
    pub fn read_ply(path: &Path) -> Result<Self, PlyError> {
        let file = PlyFile::read(path)?;
        let bad = |m: String| PlyError::format(path, m);
        let el = file
            .element("vertex")
            .ok_or_else(|| bad("no vertex element".into()))?;
        let rest = el
            .properties
            .iter()
            .filter(|p| p.name.starts_with("f_rest_"))
            .count();
        let degree = match rest {
            0 => 0,
            9 => 1,
            24 => 2,
            45 => 3,
            r => return Err(bad(format!("{r} f_rest properties is no SH degree"))),
        };
        let mut g = Gaussians::new(degree);
        // cols: x y z, f_dc (3), f_rest (3(k-1)), opacity, scale (3), rot (4).
        let cols: Vec<usize> = g
            .ply_properties()
            .iter()
            .filter(|p| !matches!(p.as_str(), "nx" | "ny" | "nz"))
            .map(|p| {
                el.scalar(p)
                    .ok_or_else(|| bad(format!("missing property {p}")))
            })
            .collect::<Result<_, _>>()?;
        let k = g.sh_coeffs();
        let s = g.stride();
        g.data = Vec::with_capacity(el.count * s);
        file.rows("vertex", |_, row| {
            let v = |j: usize| row.values[cols[j]] as f32;
            let mut r = vec![0.0f32; s];
            for c in 0..3 {
                r[MEAN + c] = v(c);
                r[SH + c] = v(3 + c);
                r[LOG_SCALE + c] = v(7 + 3 * (k - 1) + c);
            }
            for c in 0..3 {
                for j in 1..k {
                    r[SH + 3 * j + c] = v(6 + c * (k - 1) + j - 1);
                }
            }
            r[OPACITY] = v(6 + 3 * (k - 1));
            for c in 0..4 {
                r[ROTATION + c] = v(10 + 3 * (k - 1) + c);
            }
            g.data.extend_from_slice(&r);
            Ok(())
        })?;
        Ok(g)
    }
}

/// Gaussians resident on the GPU (the same flat records).
pub struct GpuGaussians {
    pub buffer: GpuBuffer<f32>,
    pub len: u32,
    pub sh_degree: u32,
}

impl GpuGaussians {
    /// Floats per record.
    pub fn stride(&self) -> usize {
        stride(self.sh_degree)
    }

    pub fn sh_coeffs(&self) -> u32 {
        sh_coeffs(self.sh_degree) as u32
    }
}
