//! The data that flows between the stages, with its files: per-view depth maps (MVS →
//! filtering, fusion, TSDF, training targets), point clouds with visibility (fusion →
//! meshing, Gaussian initialisation) and triangle meshes (meshing → cleaning, export).
//! Stages depend on these types; these types depend on no stage.

pub mod depth_map;
pub mod mesh;
pub mod point_cloud;

pub use depth_map::{DepthMap, depth_path, view_file_stem};
pub use mesh::Mesh;
pub use point_cloud::PointCloud;
