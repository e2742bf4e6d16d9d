//! Surface extraction: Delaunay tetrahedralization of the fused samples, visibility graph cut,
//! cleaning, an optional face budget (meshoptimizer). The mesh is flat arrays with u32 indices.

pub mod clean;
pub mod delaunay;
pub mod graphcut;
pub mod grid;
pub mod maxflow;
pub mod run;
pub mod simplify;
pub mod thin;
pub mod tsdf;

use std::hash::{BuildHasherDefault, DefaultHasher};

use comvs_core::data::Mesh;

/// A hash map with a fixed hasher: its iteration order, which some steps follow, is then the
/// same on every run (std's default hasher is seeded per process, which made meshes differ
/// between runs on the same input).
pub type FixedMap<K, V> = std::collections::HashMap<K, V, BuildHasherDefault<DefaultHasher>>;
/// A hash set with a fixed hasher (see [`FixedMap`]).
pub type FixedSet<K> = std::collections::HashSet<K, BuildHasherDefault<DefaultHasher>>;
