//! Multi-view stereo: source-view selection, image pyramids, PatchMatch, filtering and fusion.

pub mod filter;
pub mod fusion;
pub mod patchmatch;
pub mod pyramid;
pub mod run;
pub mod view_selection;
