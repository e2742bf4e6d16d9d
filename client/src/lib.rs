//! The client side of the service, without any GPU dependency (so `comvs submit` builds and
//! runs on a laptop with no GPU stack, and CI checks that it never links wgpu):
//!
//! - [`remote`]: the HTTP API as typed calls, for clients and for workers;
//! - [`submit`]: `comvs submit` (upload, commit, follow, download), shared by the `comvs` CLI
//!   and the standalone `comvs-submit` binary.

pub mod remote;
pub mod submit;
