//! Camera models as COLMAP defines them, and the pinhole intrinsics everything downstream uses.
//!
//! Pixel convention (COLMAP): pixel (u, v) covers [u, u+1) × [v, v+1), its centre is at
//! (u + 0.5, v + 0.5), and the principal point is given in those continuous coordinates.

use serde::{Deserialize, Serialize};

/// The COLMAP camera models we read. Ids are COLMAP's `model_id` in `cameras.bin`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum CameraModel {
    /// f, cx, cy
    SimplePinhole,
    /// fx, fy, cx, cy
    Pinhole,
    /// f, cx, cy, k
    SimpleRadial,
    /// f, cx, cy, k1, k2
    Radial,
    /// fx, fy, cx, cy, k1, k2, p1, p2
    Opencv,
    /// fx, fy, cx, cy, k1, k2, k3, k4 (equidistant fisheye)
    OpencvFisheye,
    /// fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6 (rational radial)
    FullOpencv,
}

impl CameraModel {
    pub const ALL: [CameraModel; 7] = [
        Self::SimplePinhole,
        Self::Pinhole,
        Self::SimpleRadial,
        Self::Radial,
        Self::Opencv,
        Self::OpencvFisheye,
        Self::FullOpencv,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::SimplePinhole => "SIMPLE_PINHOLE",
            Self::Pinhole => "PINHOLE",
            Self::SimpleRadial => "SIMPLE_RADIAL",
            Self::Radial => "RADIAL",
            Self::Opencv => "OPENCV",
            Self::OpencvFisheye => "OPENCV_FISHEYE",
            Self::FullOpencv => "FULL_OPENCV",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    pub fn colmap_id(self) -> i32 {
        match self {
            Self::SimplePinhole => 0,
            Self::Pinhole => 1,
            Self::SimpleRadial => 2,
            Self::Radial => 3,
            Self::Opencv => 4,
            Self::OpencvFisheye => 5,
            Self::FullOpencv => 6,
        }
    }

    pub fn from_colmap_id(id: i32) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.colmap_id() == id)
    }

    pub fn param_count(self) -> usize {
        self.param_names().len()
    }

    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            Self::SimplePinhole => &["f", "cx", "cy"],
            Self::Pinhole => &["fx", "fy", "cx", "cy"],
            Self::SimpleRadial => &["f", "cx", "cy", "k"],
            Self::Radial => &["f", "cx", "cy", "k1", "k2"],
            Self::Opencv => &["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"],
            Self::OpencvFisheye => &["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"],
            Self::FullOpencv => &[
                "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
            ],
        }
    }
}

/// Pinhole intrinsics in pixels, principal point in continuous pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Intrinsics of the same camera after resampling a `from` image to `to` pixels.
    pub fn scaled(&self, from: (u32, u32), to: (u32, u32)) -> Self {
        let sx = to.0 as f64 / from.0 as f64;
        let sy = to.1 as f64 / from.1 as f64;
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }

    /// Pixel coordinates of a camera-frame point (z > 0 expected).
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        [
            self.fx * p[0] / p[2] + self.cx,
            self.fy * p[1] / p[2] + self.cy,
        ]
    }

    /// The camera-frame ray through continuous pixel coordinates (x, y), with z = 1.
    pub fn unproject(&self, x: f64, y: f64) -> [f64; 3] {
        [(x - self.cx) / self.fx, (y - self.cy) / self.fy, 1.0]
    }
}

/// Lens distortion in normalised image coordinates, as COLMAP applies it. Brown–Conrady
/// (RADIAL, OPENCV, FULL_OPENCV): radial factor (1 + k1 r² + k2 r⁴ + k3 r⁶) /
/// (1 + k4 r² + k5 r⁴ + k6 r⁶) plus tangential p1, p2. Fisheye (OPENCV_FISHEYE): equidistant,
/// θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸) with θ = atan r.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
    pub k4: f64,
    pub k5: f64,
    pub k6: f64,
    pub fisheye: bool,
}

impl Distortion {
    pub const NONE: Distortion = Distortion {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
        k4: 0.0,
        k5: 0.0,
        k6: 0.0,
        fisheye: false,
    };

    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    /// Distorted normalised coordinates of undistorted normalised (u, v).
    pub fn apply(&self, u: f64, v: f64) -> (f64, f64) {
        let r2 = u * u + v * v;
        if self.fisheye {
            let r = r2.sqrt();
            if r < 1e-12 {
                return (u, v);
            }
            let t = r.atan();
            let t2 = t * t;
            let poly = 1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4)));
            let s = t * poly / r;
            return (u * s, v * s);
        }
        let uv = u * v;
        let radial = (1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3)))
            / (1.0 + r2 * (self.k4 + r2 * (self.k5 + r2 * self.k6)));
        let du = 2.0 * self.p1 * uv + self.p2 * (r2 + 2.0 * u * u);
        let dv = 2.0 * self.p2 * uv + self.p1 * (r2 + 2.0 * v * v);
        (u * radial + du, v * radial + dv)
    }
}

/// A camera as stored in the model: id, model, image size, raw parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub id: u32,
    pub model: CameraModel,
    pub width: u32,
    pub height: u32,
    pub params: Vec<f64>,
}

impl Camera {
    /// Splits the parameters into pinhole intrinsics and distortion.
    /// The parameter count must match the model (the readers guarantee it).
    pub fn intrinsics(&self) -> (Intrinsics, Distortion) {
        let p = &self.params;
        let none = Distortion::NONE;
        match self.model {
            CameraModel::SimplePinhole => (pinhole(p[0], p[0], p[1], p[2]), none),
            CameraModel::Pinhole => (pinhole(p[0], p[1], p[2], p[3]), none),
            CameraModel::SimpleRadial => (
                pinhole(p[0], p[0], p[1], p[2]),
                Distortion { k1: p[3], ..none },
            ),
            CameraModel::Radial => (
                pinhole(p[0], p[0], p[1], p[2]),
                Distortion {
                    k1: p[3],
                    k2: p[4],
                    ..none
                },
            ),
            CameraModel::Opencv => (
                pinhole(p[0], p[1], p[2], p[3]),
                Distortion {
                    k1: p[4],
                    k2: p[5],
                    p1: p[6],
                    p2: p[7],
                    ..none
                },
            ),
            CameraModel::OpencvFisheye => (
                pinhole(p[0], p[1], p[2], p[3]),
                Distortion {
                    k1: p[4],
                    k2: p[5],
                    k3: p[6],
                    k4: p[7],
                    fisheye: true,
                    ..none
                },
            ),
            CameraModel::FullOpencv => (
                pinhole(p[0], p[1], p[2], p[3]),
                Distortion {
                    k1: p[4],
                    k2: p[5],
                    p1: p[6],
                    p2: p[7],
                    k3: p[8],
                    k4: p[9],
                    k5: p[10],
                    k6: p[11],
                    fisheye: false,
                },
            ),
        }
    }
}

fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Intrinsics {
    Intrinsics { fx, fy, cx, cy }
}

/// Output size when the longer side is limited to `max_size` (never upscales).
pub fn fit_size(width: u32, height: u32, max_size: u32) -> (u32, u32) {
    let longest = width.max(height);
    if longest <= max_size || max_size == 0 {
        return (width, height);
    }
    let s = max_size as f64 / longest as f64;
    let w = ((width as f64 * s).round() as u32).clamp(1, max_size);
    let h = ((height as f64 * s).round() as u32).clamp(1, max_size);
    (w, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_names_and_ids_round_trip() {
        for m in CameraModel::ALL {
            assert_eq!(CameraModel::from_name(m.name()), Some(m));
            assert_eq!(CameraModel::from_colmap_id(m.colmap_id()), Some(m));
        }
        assert_eq!(CameraModel::from_name("FISHEYE"), None);
    }

    /// The models agree where they overlap: FULL_OPENCV with k3..k6 = 0 is OPENCV, and a
    /// fisheye with small angles is close to the pinhole.
    #[test]
    fn distortion_models_agree_where_they_overlap() {
        let opencv = Camera {
            id: 1,
            model: CameraModel::Opencv,
            width: 10,
            height: 10,
            params: vec![5.0, 5.0, 5.0, 5.0, -0.1, 0.02, 0.001, -0.002],
        };
        let mut full = opencv.clone();
        full.model = CameraModel::FullOpencv;
        full.params.extend([0.0; 4]);
        let (_, a) = opencv.intrinsics();
        let (_, b) = full.intrinsics();
        for (u, v) in [(0.1, -0.2), (0.4, 0.3), (-0.5, 0.05)] {
            assert_eq!(a.apply(u, v), b.apply(u, v));
        }
        // k3 adds u·k3·r⁶ to the radial term.
        full.params[8] = 0.5;
        let (_, c) = full.intrinsics();
        let (u, v) = (0.4f64, 0.3f64);
        let r6 = (u * u + v * v).powi(3);
        assert!((c.apply(u, v).0 - a.apply(u, v).0 - u * 0.5 * r6).abs() < 1e-12);
        let fish = Camera {
            model: CameraModel::OpencvFisheye,
            params: vec![5.0, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0, 0.0],
            ..opencv
        };
        let (_, f) = fish.intrinsics();
        assert!(!f.is_none());
        let (x, _) = f.apply(1e-3, 0.0);
        assert!((x - 1e-3).abs() < 1e-9);
        // Equidistant: a point at 45° lands at radius π/4.
        let (x, y) = f.apply(1.0, 0.0);
        assert!((x - std::f64::consts::FRAC_PI_4).abs() < 1e-12 && y == 0.0);
    }

    #[test]
    fn fit_size_limits_the_longer_side() {
        assert_eq!(fit_size(512, 384, 1600), (512, 384));
        assert_eq!(fit_size(512, 384, 256), (256, 192));
        assert_eq!(fit_size(4000, 3000, 1600), (1600, 1200));
        assert_eq!(fit_size(3000, 4000, 1600), (1200, 1600));
    }

    #[test]
    fn scaled_intrinsics_keep_pixel_centres() {
        let k = pinhole(460.8, 460.8, 256.0, 192.0);
        let half = k.scaled((512, 384), (256, 192));
        // The centre of full-res pixel block (2u, 2u+1) is the centre of half-res pixel u.
        let p = [0.1, -0.2, 1.5];
        let full = k.project(p);
        let h = half.project(p);
        assert!((full[0] / 2.0 - h[0]).abs() < 1e-12 && (full[1] / 2.0 - h[1]).abs() < 1e-12);
    }
}
