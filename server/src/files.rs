//! The file store under the data directory: `jobs/{id}/input/…` (the uploaded capture) and
//! `jobs/{id}/artifacts/…` (what workers upload). Paths from requests are checked here
//! before they touch the disk.

use std::path::{Path, PathBuf};

use crate::error::ApiError;

/// Checks a client- or worker-supplied relative path: `/`-separated, no empty, `.` or `..`
/// components, no backslashes or control characters, at most 512 bytes.
pub fn check_relative_path(path: &str) -> Result<(), ApiError> {
    let bad = |why: &str| ApiError::bad_request("bad_path", format!("file path {path:?}: {why}"));
    if path.is_empty() {
        return Err(bad("empty"));
    }
    if path.len() > 512 {
        return Err(bad("longer than 512 bytes"));
    }
    if path.starts_with('/') {
        return Err(bad("must be relative (no leading '/')"));
    }
    if path.chars().any(|c| c == '\\' || c.is_control()) {
        return Err(bad("backslashes and control characters are not allowed"));
    }
    for part in path.split('/') {
        match part {
            "" => return Err(bad("empty path component ('//' or trailing '/')")),
            "." | ".." => return Err(bad("'.' and '..' components are not allowed")),
            _ => {}
        }
    }
    Ok(())
}

pub fn job_dir(jobs_dir: &Path, id: &str) -> PathBuf {
    jobs_dir.join(id)
}

pub fn input_dir(jobs_dir: &Path, id: &str) -> PathBuf {
    job_dir(jobs_dir, id).join("input")
}

pub fn artifacts_dir(jobs_dir: &Path, id: &str) -> PathBuf {
    job_dir(jobs_dir, id).join("artifacts")
}

/// Removes a job's files (after its row is gone); a missing directory is fine.
pub async fn remove_job_dir(jobs_dir: &Path, id: &str) -> std::io::Result<()> {
    match tokio::fs::remove_dir_all(job_dir(jobs_dir, id)).await {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_checked() {
        for ok in [
            "images/0001.png",
            "sparse/0/cameras.txt",
            "a b/c-d_e.JPG",
            "x..y",
        ] {
            assert!(check_relative_path(ok).is_ok(), "{ok}");
        }
        for bad in [
            "",
            "/etc/passwd",
            "../x",
            "a/../b",
            "a/./b",
            "a//b",
            "a/",
            "a\\b",
            "a\0b",
            ".",
        ] {
            assert!(check_relative_path(bad).is_err(), "{bad:?}");
        }
    }
}
