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

/// `base/rel` for a request's path `rel` under a job's `input/` or `artifacts/` directory
/// (`base`, inside `jobs_dir`): the path is checked ([`check_relative_path`]), and no existing
/// component from the job's directory down may be a symbolic link — the server never makes
/// one, so one there was planted, and following it could leave the data directory.
pub async fn inside(jobs_dir: &Path, base: &Path, rel: &str) -> Result<PathBuf, ApiError> {
    check_relative_path(rel)?;
    let below = base.strip_prefix(jobs_dir).map_err(|_| {
        ApiError::internal(format!(
            "{} is not under the jobs directory",
            base.display()
        ))
    })?;
    let mut at = jobs_dir.to_path_buf();
    for part in below.components().chain(Path::new(rel).components()) {
        at.push(part);
        match tokio::fs::symlink_metadata(&at).await {
            Ok(m) if m.file_type().is_symlink() => {
                tracing::warn!(path = %at.display(), "refused a path through a symbolic link");
                return Err(ApiError::bad_request(
                    "bad_path",
                    format!("file path {rel:?} passes through a symbolic link on the server"),
                ));
            }
            Ok(_) => {}
            // The rest does not exist yet (an upload creates it).
            Err(_) => break,
        }
    }
    Ok(base.join(rel))
}

/// The first symbolic link under `dir` (itself included), if any.
pub fn find_symlink(dir: &Path) -> Option<PathBuf> {
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(meta) = std::fs::symlink_metadata(&d) else {
            continue;
        };
        if meta.file_type().is_symlink() {
            return Some(d);
        }
        if meta.is_dir()
            && let Ok(entries) = std::fs::read_dir(&d)
        {
            stack.extend(entries.flatten().map(|e| e.path()));
        }
    }
    None
}

/// Removes the `NAME.part-LEASE` files of artifact uploads a crash or kill cut off: after a
/// restart no upload is in flight, so none of them will be completed.
pub async fn remove_partial_artifacts(jobs_dir: &Path, id: &str) -> std::io::Result<usize> {
    remove_partial_artifacts_untouched(jobs_dir, id, std::time::Duration::ZERO).await
}

/// [`remove_partial_artifacts`] for those not written to for `untouched` at least (replicas
/// sharing a data directory: younger ones may be another replica's upload in progress).
pub async fn remove_partial_artifacts_untouched(
    jobs_dir: &Path,
    id: &str,
    untouched: std::time::Duration,
) -> std::io::Result<usize> {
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
                let age = entry
                    .metadata()
                    .await?
                    .modified()
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .unwrap_or_default();
                if age < untouched {
                    continue;
                }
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
