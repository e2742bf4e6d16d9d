//! Files the pipeline publishes: point clouds (PLY + visibility), COLMAP dense workspaces.

pub mod colmap_workspace;
pub mod gltf;
pub mod ply;
