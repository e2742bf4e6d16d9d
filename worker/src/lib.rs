#![allow(clippy::needless_range_loop)] // index loops over fixed-size geometry are clearer than zips here
//! The CoMVS-GS reconstruction pipeline as a library. Folders follow the data flow:
//! `scene` (input, from comvs-core) → `mvs` (view selection, PatchMatch) → … ; `gpu` is the
//! runtime every kernel uses.

pub mod agent;
pub mod export;
pub mod gpu;
pub mod mesh;
pub mod mvs;
pub mod overrides;
pub mod pipeline;
pub mod remote;
pub mod splat;
pub mod submit;

/// Capture input and validation live in `comvs-core` so the server can use them without wgpu.
pub use comvs_core::scene;
pub use comvs_core::{geometry, wire};
