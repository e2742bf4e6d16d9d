//! File formats of the data that flows between stages: PLY (points, meshes, 3DGS splats) and
//! PFM (depth, normal and confidence maps). Readers take untrusted bytes: every count and
//! offset they read is checked against the data before it is used, so a malformed file is an
//! error, never a panic or a huge allocation.

pub mod pfm;
pub mod ply;
