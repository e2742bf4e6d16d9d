//! A job's declared input files (what was received) and the artifacts workers uploaded.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, now_ms};

#[derive(Debug, Clone)]
pub struct FileRow {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub received: u64,
    pub complete: bool,
}

fn file_from_row(r: &AnyRow) -> FileRow {
    FileRow {
        path: r.get("path"),
        size: r.get::<i64, _>("size") as u64,
        sha256: r.get("sha256"),
        received: r.get::<i64, _>("received") as u64,
        complete: r.get::<i64, _>("complete") != 0,
    }
}

pub async fn files(db: &Db, job_id: &str) -> Result<Vec<FileRow>, sqlx::Error> {
    let rows = sqlx::query("SELECT * FROM job_files WHERE job_id = $1 ORDER BY path")
        .bind(job_id)
        .fetch_all(&db.pool)
        .await?;
    Ok(rows.iter().map(file_from_row).collect())
}

pub async fn file(db: &Db, job_id: &str, path: &str) -> Result<Option<FileRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM job_files WHERE job_id = $1 AND path = $2")
        .bind(job_id)
        .bind(path)
        .fetch_optional(&db.pool)
        .await?;
    Ok(row.as_ref().map(file_from_row))
}

pub async fn set_file_received(
    db: &Db,
    job_id: &str,
    path: &str,
    received: u64,
    complete: bool,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "UPDATE job_files SET received = $1, complete = $2 WHERE job_id = $3 AND path = $4",
    )
    .bind(received as i64)
    .bind(i64::from(complete))
    .bind(job_id)
    .bind(path)
    .execute(&db.pool)
    .await?;
    Ok(())
}

// Artifacts.

#[derive(Debug, Clone)]
pub struct ArtifactRow {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub kind: String,
}

pub async fn artifacts(
    db: &Db,
    job_id: &str,
    kind: Option<&str>,
) -> Result<Vec<ArtifactRow>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT path, size, sha256, kind FROM artifacts
         WHERE job_id = $1 AND ($2 IS NULL OR kind = $3) ORDER BY path",
    )
    .bind(job_id)
    .bind(kind)
    .bind(kind)
    .fetch_all(&db.pool)
    .await?;
    Ok(rows
        .iter()
        .map(|r| ArtifactRow {
            path: r.get(0),
            size: r.get::<i64, _>(1) as u64,
            sha256: r.get(2),
            kind: r.get(3),
        })
        .collect())
}

pub async fn artifact_exists(db: &Db, job_id: &str, path: &str) -> Result<bool, sqlx::Error> {
    let n: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM artifacts WHERE job_id = $1 AND path = $2")
            .bind(job_id)
            .bind(path)
            .fetch_one(&db.pool)
            .await?;
    Ok(n > 0)
}

pub async fn upsert_artifact(
    db: &Db,
    job_id: &str,
    path: &str,
    size: u64,
    sha256: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO artifacts (job_id, path, size, sha256, created_at) VALUES ($1, $2, $3, $4, $5)
         ON CONFLICT (job_id, path) DO UPDATE SET size = excluded.size,
            sha256 = excluded.sha256, created_at = excluded.created_at",
    )
    .bind(job_id)
    .bind(path)
    .bind(size as i64)
    .bind(sha256)
    .bind(now_ms())
    .execute(&db.pool)
    .await?;
    Ok(())
}

/// Marks uploaded artifacts as `kind`; returns the paths that were never uploaded.
pub async fn mark_artifacts(
    db: &Db,
    job_id: &str,
    paths: &[String],
    kind: &str,
) -> Result<Vec<String>, sqlx::Error> {
    let mut missing = Vec::new();
    for p in paths {
        let r = sqlx::query("UPDATE artifacts SET kind = $1 WHERE job_id = $2 AND path = $3")
            .bind(kind)
            .bind(job_id)
            .bind(p)
            .execute(&db.pool)
            .await?;
        if r.rows_affected() == 0 {
            missing.push(p.clone());
        }
    }
    Ok(missing)
}
