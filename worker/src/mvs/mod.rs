//! Multi-view stereo: source-view selection, image pyramids, PatchMatch, filtering and fusion.

pub mod depth_map;
pub mod patchmatch;
pub mod pyramid;
pub mod view_selection;
