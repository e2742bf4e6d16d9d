//! Multi-view stereo: source-view selection, image pyramids, (later) PatchMatch, filtering and
//! fusion.

pub mod pyramid;
pub mod view_selection;
