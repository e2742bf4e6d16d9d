//! glTF 2.0 binary (`.glb`) of a triangle mesh: POSITION, NORMAL, COLOR_0 and u32 indices, in
//! one buffer, written with the `gltf` crate's types and GLB container. Checked by the Khronos
//! glTF validator and read back with the `gltf` crate in the tests.
//!
//! So that viewers show it as captured: a non-metallic, fully rough, double-sided material
//! whose base colour is the vertex colour (without one the glTF default is metallic 1, which
//! renders dark); COLOR_0 in linear RGB as glTF defines it (the mesh's sRGB bytes are
//! decoded, stored as normalised u16 so darks keep their precision); and the node rotates
//! the capture's up direction onto glTF's +Y. Vertex positions stay in the capture's world
//! frame (the node's rotation is the only change), so `mesh.ply` and the glb share coordinates
//! once the node transform is applied.
//!
//! [`read_glb`] reads a glb back (ours or another tool's) into a [`Mesh`]: the triangles of
//! the default scene with the node transforms applied, COLOR_0 encoded back to sRGB.

//!
//! `write.rs` makes the glb, `read.rs` reads one; the colour encodings and the up rotation
//! both directions share are here.

mod read;
#[cfg(test)]
mod tests;
mod write;

pub use read::{GlbError, from_glb, read_glb, scene_to_capture};
pub use write::{to_glb, write_glb};

/// sRGB-encoded 8-bit → linear, as normalised u16.
pub(super) fn srgb_to_linear_u16(c: u8) -> u16 {
    let c = c as f64 / 255.0;
    let l = if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    };
    (l * 65535.0).round() as u16
}

/// The unit quaternion (x, y, z, w), glTF's order, rotating `up` onto +Y.
pub(super) fn up_to_y(up: [f64; 3]) -> [f64; 4] {
    let u = glam::DVec3::from_array(up).normalize();
    glam::DQuat::from_rotation_arc(u, glam::DVec3::Y).to_array()
}

/// Linear (0–1) → sRGB-encoded 8-bit, the inverse of [`srgb_to_linear_u16`].
pub(super) fn linear_to_srgb_u8(l: f32) -> u8 {
    let l = (l as f64).clamp(0.0, 1.0);
    let s = if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    // `as` saturates, and a NaN becomes 0.
    (s * 255.0).round() as u8
}
