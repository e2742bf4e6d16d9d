//! Registered workers (bound to the token that registered them) and stored tokens.

use sqlx::Row;

use super::{Db, Dialect, now_ms};

pub async fn register_worker(
    db: &Db,
    id: &str,
    name: &str,
    version: Option<&str>,
    gpu: Option<&str>,
    token_hash: &str,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query(
        "INSERT INTO workers (id, name, version, gpu, token_hash, registered_at, last_seen_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7)",
    )
    .bind(id)
    .bind(name)
    .bind(version)
    .bind(gpu)
    .bind(token_hash)
    .bind(now)
    .bind(now)
    .execute(&db.pool)
    .await?;
    Ok(())
}

/// The hash of the token that registered worker `id`: `None` when there is no such worker,
/// `Some(None)` for a worker registered before workers were bound to tokens.
pub async fn worker_token(db: &Db, id: &str) -> Result<Option<Option<String>>, sqlx::Error> {
    sqlx::query_scalar("SELECT token_hash FROM workers WHERE id = $1")
        .bind(id)
        .fetch_optional(&db.pool)
        .await
}

/// The hash of the token behind the worker that holds `lease` (see [`worker_token`]); `None`
/// when no job carries that lease.
pub async fn lease_token(db: &Db, lease: &str) -> Result<Option<Option<String>>, sqlx::Error> {
    sqlx::query_scalar(
        "SELECT w.token_hash FROM jobs j LEFT JOIN workers w ON w.id = j.lease_worker
         WHERE j.lease_id = $1",
    )
    .bind(lease)
    .fetch_optional(&db.pool)
    .await
}

pub async fn touch_worker(db: &Db, id: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("UPDATE workers SET last_seen_at = $1 WHERE id = $2")
        .bind(now_ms())
        .bind(id)
        .execute(&db.pool)
        .await?;
    Ok(r.rows_affected() == 1)
}

/// A registered worker as the dashboard lists it, with the job it is running (if any).
#[derive(Debug, Clone)]
pub struct WorkerRow {
    pub id: String,
    pub name: String,
    pub version: Option<String>,
    pub gpu: Option<String>,
    pub registered_at: i64,
    /// Its last lease request or heartbeat.
    pub last_seen_at: i64,
    pub job_id: Option<String>,
    pub stage: Option<String>,
}

/// The workers seen most recently first (at most `limit`).
pub async fn list_workers(db: &Db, limit: i64) -> Result<Vec<WorkerRow>, sqlx::Error> {
    // The larger of two values: MAX(a, b) in SQLite, GREATEST(a, b) in PostgreSQL.
    let greatest = match db.dialect {
        Dialect::Sqlite => "MAX",
        Dialect::Postgres => "GREATEST",
    };
    let sql = format!(
        "SELECT w.id, w.name, w.version, w.gpu, w.registered_at,
                {greatest}(w.last_seen_at, COALESCE(j.updated_at, 0)) AS seen, j.id AS job_id,
                j.stage
         FROM workers w LEFT JOIN jobs j ON j.lease_worker = w.id AND j.state = 'running'
         ORDER BY seen DESC, w.id LIMIT $1"
    );
    let rows = sqlx::query(&sql).bind(limit).fetch_all(&db.pool).await?;
    Ok(rows
        .iter()
        .map(|r| WorkerRow {
            id: r.get("id"),
            name: r.get("name"),
            version: r.get("version"),
            gpu: r.get("gpu"),
            registered_at: r.get("registered_at"),
            last_seen_at: r.get("seen"),
            job_id: r.get("job_id"),
            stage: r.get("stage"),
        })
        .collect())
}

pub async fn worker_count(db: &Db) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COUNT(*) FROM workers")
        .fetch_one(&db.pool)
        .await
}

pub async fn insert_token(
    db: &Db,
    hash: &str,
    scope: &str,
    name: Option<&str>,
) -> Result<(), sqlx::Error> {
    sqlx::query("INSERT INTO tokens (hash, scope, name, created_at) VALUES ($1, $2, $3, $4)")
        .bind(hash)
        .bind(scope)
        .bind(name)
        .bind(now_ms())
        .execute(&db.pool)
        .await?;
    Ok(())
}

pub async fn token_scope(db: &Db, hash: &str) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT scope FROM tokens WHERE hash = $1")
        .bind(hash)
        .fetch_optional(&db.pool)
        .await
}
