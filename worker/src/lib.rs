#![allow(clippy::needless_range_loop)] // index loops over fixed-size geometry are clearer than zips here
//! The CoMVS-GS reconstruction pipeline as a library. Folders follow the data flow (see
//! ARCHITECTURE.md): capture input and the data types come from `comvs-core`; `mvs` (view
//! selection, PatchMatch, filtering, fusion) → `splat` (planar Gaussians) → `mesh` (Delaunay,
//! graph cut, cleaning, TSDF) → `export` (glTF, COLMAP workspace); `pipeline` runs them as
//! ordered stages; `gpu` is the runtime every kernel uses; `agent` is the worker process.
//! Stage modules never import each other's internals: they meet in `comvs_core::data`.

pub mod agent;
pub mod export;
pub mod gpu;
pub mod inspect;
pub mod mesh;
pub mod mutual;
pub mod mvs;
pub mod pipeline;
pub mod refine;
pub mod splat;
