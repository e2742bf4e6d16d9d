//! Small fixed-size linear algebra in f64 for poses and camera geometry.
//!
//! Poses follow COLMAP: `x_cam = R · x_world + t`, camera axes x right, y down, z forward.
//! Quaternions are (w, x, y, z) and Hamilton, as COLMAP stores them.

//!
//! The arithmetic is glam's (`DVec3`, `DMat3`, `DQuat`); values are stored and passed as
//! plain arrays (`[f64; 3]`, row-major `[[f64; 3]; 3]`) because that is what the file formats,
//! the GPU structs and serde see.

use glam::{DMat3, DQuat, DVec3};

pub type Vec3 = [f64; 3];
/// Row-major 3×3 matrix: `m[row][col]`.
pub type Mat3 = [[f64; 3]; 3];

pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn v(a: Vec3) -> DVec3 {
    DVec3::from_array(a)
}

/// glam is column-major: the rows of ours are its columns of the transpose.
fn m(a: &Mat3) -> DMat3 {
    DMat3::from_cols_array_2d(a).transpose()
}

fn rows(a: DMat3) -> Mat3 {
    a.transpose().to_cols_array_2d()
}

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    (v(a) + v(b)).to_array()
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    (v(a) - v(b)).to_array()
}

pub fn scale(a: Vec3, s: f64) -> Vec3 {
    (v(a) * s).to_array()
}

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    v(a).dot(v(b))
}

pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    v(a).cross(v(b)).to_array()
}

pub fn norm(a: Vec3) -> f64 {
    v(a).length()
}

pub fn distance(a: Vec3, b: Vec3) -> f64 {
    v(a).distance(v(b))
}

/// Unit vector along `a`; the zero vector stays zero.
pub fn normalize(a: Vec3) -> Vec3 {
    v(a).normalize_or_zero().to_array()
}

/// Angle between two directions in radians, robust near 0 and π.
pub fn angle_between(a: Vec3, b: Vec3) -> f64 {
    v(a).cross(v(b)).length().atan2(v(a).dot(v(b)))
}

pub fn mat_vec(a: &Mat3, b: Vec3) -> Vec3 {
    (m(a) * v(b)).to_array()
}

pub fn transpose(a: &Mat3) -> Mat3 {
    rows(m(a).transpose())
}

pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    rows(m(a) * m(b))
}

pub fn determinant(a: &Mat3) -> f64 {
    m(a).determinant()
}

/// Rotation matrix of a unit quaternion (w, x, y, z); the input is normalised first.
pub fn quat_to_rotation(q: [f64; 4]) -> Mat3 {
    rows(DMat3::from_quat(
        DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize(),
    ))
}

/// Unit quaternion (w, x, y, z) with w ≥ 0 of a rotation matrix.
pub fn rotation_to_quat(a: &Mat3) -> [f64; 4] {
    let q = DQuat::from_mat3(&m(a)).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    [q.w, q.x, q.y, q.z]
}

/// World-to-camera rigid transform, `x_cam = rotation · x_world + translation` (COLMAP).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    pub rotation: Mat3,
    pub translation: Vec3,
}

impl Pose {
    pub fn from_quat_translation(q: [f64; 4], translation: Vec3) -> Self {
        Self {
            rotation: quat_to_rotation(q),
            translation,
        }
    }

    pub fn to_camera(&self, world: Vec3) -> Vec3 {
        add(mat_vec(&self.rotation, world), self.translation)
    }

    /// Camera centre in world coordinates, `C = −Rᵀ t`.
    pub fn centre(&self) -> Vec3 {
        scale(mat_vec(&transpose(&self.rotation), self.translation), -1.0)
    }

    /// The optical axis (camera +z) in world coordinates.
    pub fn viewing_direction(&self) -> Vec3 {
        self.rotation[2]
    }

    pub fn quaternion(&self) -> [f64; 4] {
        rotation_to_quat(&self.rotation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trip() {
        for q in [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.6083, 0.7928, -0.0297, 0.0228],
            [0.1, -0.7, 0.3, 0.6],
        ] {
            let n = q.iter().map(|c: &f64| c * c).sum::<f64>().sqrt();
            let q = q.map(|c| c / n);
            let r = quat_to_rotation(q);
            assert!((determinant(&r) - 1.0).abs() < 1e-12);
            let back = rotation_to_quat(&r);
            let same = q.iter().zip(back).all(|(a, b)| (a - b).abs() < 1e-9);
            let opposite = q.iter().zip(back).all(|(a, b)| (a + b).abs() < 1e-9);
            assert!(same || opposite, "{q:?} -> {back:?}");
        }
    }

    #[test]
    fn centre_maps_to_camera_origin() {
        let pose = Pose::from_quat_translation([0.9, 0.1, -0.3, 0.2], [0.5, -1.0, 2.0]);
        let c = pose.to_camera(pose.centre());
        assert!(norm(c) < 1e-12);
    }
}
