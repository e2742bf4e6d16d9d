//! The file store under the data directory: `jobs/{id}/input/…` (the uploaded capture) and
//! `jobs/{id}/artifacts/…` (what workers upload). Paths from requests are checked here
//! before they touch the disk.

use std::path::{Path, PathBuf};

use crate::error::ApiError;

/// Checks a client- or worker-supplied relative path with the one rule the CLI and the worker
/// use too ([`comvs_core::paths::check_relative_path`]).
pub fn check_relative_path(path: &str) -> Result<(), ApiError> {
    comvs_core::paths::check_relative_path(path)
        .map_err(|why| ApiError::bad_request("bad_path", format!("file path {path:?}: {why}")))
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

/// Removes the `NAME.part-LEASE` files of artifact uploads a crash or kill cut off: after a
/// restart no upload is in flight, so none of them will be completed.
pub async fn remove_partial_artifacts(jobs_dir: &Path, id: &str) -> std::io::Result<usize> {
    let mut removed = 0;
    let mut stack = vec![artifacts_dir(jobs_dir, id)];
    while let Some(dir) = stack.pop() {
        let mut entries = match tokio::fs::read_dir(&dir).await {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(e),
        };
        while let Some(entry) = entries.next_entry().await? {
            let kind = entry.file_type().await?;
            if kind.is_dir() {
                stack.push(entry.path());
            } else if entry.file_name().to_string_lossy().contains(".part-") {
                tokio::fs::remove_file(entry.path()).await?;
                removed += 1;
            }
        }
    }
    Ok(removed)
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
    fn bad_paths_are_bad_requests() {
        assert!(check_relative_path("images/0001.png").is_ok());
        let e = check_relative_path("../x").unwrap_err();
        assert_eq!((e.status.as_u16(), e.code), (400, "bad_path"));
        assert!(e.message.contains("\"../x\""), "{}", e.message);
    }
}

/// Bytes the job store takes on disk: the database file with its WAL and shared-memory files.
pub async fn database_bytes(db: &Path) -> u64 {
    let mut total = 0;
    for suffix in ["", "-wal", "-shm"] {
        let mut p = db.as_os_str().to_owned();
        p.push(suffix);
        total += tokio::fs::metadata(&p).await.map_or(0, |m| m.len());
    }
    total
}
