//! CoMVS-GS core: what the server, the client and the GPU worker share, without any GPU
//! dependency (see ARCHITECTURE.md for who may depend on whom).
//!
//! - [`scene`]: capture input formats, validation and image loading.
//! - [`options`]: every pipeline option, its defaults, `KEY=VALUE` overrides and validation.
//! - [`data`]: the data flowing between stages (depth maps, point clouds, meshes) and
//!   [`formats`]: their files (PLY, PFM).
//! - [`geometry`]: poses and small linear algebra.
//! - [`wire`]: types that cross process boundaries (CLI JSON, HTTP API).
//! - [`checksum`]: SHA-256 of uploads and artifacts.
//! - [`paths`]: the one check for relative paths that come from outside (names, uploads).
//! - [`random`]: seeded SplitMix64 for reproducible initialisation and test inputs.

pub mod checksum;
pub mod data;
pub mod formats;
pub mod geometry;
pub mod options;
pub mod paths;
pub mod random;
pub mod scene;
pub mod wire;

#[cfg(feature = "testing")]
pub mod testing;
