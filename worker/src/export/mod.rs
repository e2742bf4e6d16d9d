//! Files the pipeline publishes beyond its data types' own files: glTF meshes and COLMAP
//! dense workspaces.

pub mod colmap_workspace;
pub mod gltf;
