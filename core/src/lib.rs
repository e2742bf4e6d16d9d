//! CoMVS-GS core: what both the server and the GPU worker need, without any GPU dependency.
//!
//! - [`scene`]: capture input formats, validation and image loading.
//! - [`geometry`]: poses and small linear algebra.
//! - [`wire`]: types that cross process boundaries (CLI JSON, HTTP API).
//! - [`checksum`]: SHA-256 of uploads and artifacts.
//! - [`paths`]: the one check for relative paths that come from outside (names, uploads).

pub mod checksum;
pub mod geometry;
pub mod paths;
pub mod scene;
pub mod wire;

#[cfg(feature = "testing")]
pub mod testing;
