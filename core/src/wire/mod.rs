//! Types that cross process boundaries, written once for every side: the CLI's JSON output
//! ([`capture`]) and the HTTP API between clients, the server and workers ([`api`]).
//! Field names are a contract with users' scripts: add fields, never rename them.

pub mod api;
pub mod capture;

pub use capture::{CaptureSummary, InvalidCapture, ViewSummary};
