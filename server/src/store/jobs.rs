//! Job rows, the job view (one statement per view), job creation and deletion, the job log.

use comvs_core::wire::api::{FileSpec, JobOptions, JobState};
use sqlx::Row;
use sqlx::any::AnyRow;

use super::files::ArtifactRow;
use super::{Db, Dialect, now_ms, numbered};

#[derive(Debug, Clone)]
pub struct JobRow {
    pub id: String,
    pub name: Option<String>,
    pub state: JobState,
    pub options: JobOptions,
    pub stage: Option<String>,
    pub progress: f64,
    pub message: Option<String>,
    pub attempt: u32,
    pub max_attempts: u32,
    pub not_before: i64,
    pub error_code: Option<String>,
    pub error_message: Option<String>,
    pub checkpoint_stage: Option<String>,
    pub metrics: Option<serde_json::Value>,
    pub lease_id: Option<String>,
    pub lease_expires_at: Option<i64>,
    pub created_at: i64,
    pub updated_at: i64,
    pub queued_at: Option<i64>,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub request_hash: String,
}

pub(super) fn job_from_row(r: &AnyRow) -> JobRow {
    let state: String = r.get("state");
    let options: String = r.get("options");
    let metrics: Option<String> = r.get("metrics");
    JobRow {
        id: r.get("id"),
        name: r.get("name"),
        state: JobState::parse(&state).unwrap_or(JobState::Failed),
        options: serde_json::from_str(&options).unwrap_or_default(),
        stage: r.get("stage"),
        progress: r.get("progress"),
        message: r.get("message"),
        attempt: r.get::<i64, _>("attempt") as u32,
        max_attempts: r.get::<i64, _>("max_attempts") as u32,
        not_before: r.get("not_before"),
        error_code: r.get("error_code"),
        error_message: r.get("error_message"),
        checkpoint_stage: r.get("checkpoint_stage"),
        metrics: metrics.and_then(|m| serde_json::from_str(&m).ok()),
        lease_id: r.get("lease_id"),
        lease_expires_at: r.get("lease_expires_at"),
        created_at: r.get("created_at"),
        updated_at: r.get("updated_at"),
        queued_at: r.get("queued_at"),
        started_at: r.get("started_at"),
        finished_at: r.get("finished_at"),
        request_hash: r.get("request_hash"),
    }
}

/// A job with what its client view needs besides the row.
#[derive(Debug, Clone)]
pub struct JobDetail {
    pub row: JobRow,
    pub files: u64,
    pub files_complete: u64,
    pub bytes: u64,
    pub bytes_received: u64,
    pub queue_position: Option<u64>,
    /// Artifacts named as outputs.
    pub outputs: Vec<ArtifactRow>,
}

// One statement per job view: GET /v1/jobs/{id} is what dashboards poll. Sums are cast to
// BIGINT (PostgreSQL sums integers as NUMERIC); the outputs come as one JSON text.
const DETAIL_COLUMNS: &str = "SELECT j.*,
    (SELECT COUNT(*) FROM job_files f WHERE f.job_id = j.id) AS n_files,
    (SELECT COUNT(*) FROM job_files f WHERE f.job_id = j.id AND f.complete = 1) AS n_complete,
    (SELECT CAST(COALESCE(SUM(size), 0) AS BIGINT) FROM job_files f WHERE f.job_id = j.id)
        AS n_bytes,
    (SELECT CAST(COALESCE(SUM(received), 0) AS BIGINT) FROM job_files f WHERE f.job_id = j.id)
        AS n_received,
    CASE WHEN j.state = 'queued' THEN
        (SELECT COUNT(*) FROM jobs q WHERE q.state = 'queued'
           AND (q.queued_at < j.queued_at OR (q.queued_at = j.queued_at AND q.id < j.id)))
    END AS queue_position,";

const SQLITE_OUTPUTS: &str = "
    (SELECT json_group_array(json_array(a.path, a.size, a.sha256)) FROM
        (SELECT path, size, sha256 FROM artifacts WHERE job_id = j.id AND kind = 'output'
         ORDER BY path) a) AS outputs
    FROM jobs j";

const POSTGRES_OUTPUTS: &str = "
    (SELECT CAST(json_agg(json_build_array(a.path, a.size, a.sha256) ORDER BY a.path) AS TEXT)
        FROM artifacts a WHERE a.job_id = j.id AND a.kind = 'output') AS outputs
    FROM jobs j";

fn detail_select(db: &Db) -> String {
    let outputs = match db.dialect {
        Dialect::Sqlite => SQLITE_OUTPUTS,
        Dialect::Postgres => POSTGRES_OUTPUTS,
    };
    format!("{DETAIL_COLUMNS}{outputs}")
}

fn detail_from_row(r: &AnyRow) -> JobDetail {
    JobDetail {
        row: job_from_row(r),
        files: r.get::<i64, _>("n_files") as u64,
        files_complete: r.get::<i64, _>("n_complete") as u64,
        bytes: r.get::<i64, _>("n_bytes") as u64,
        bytes_received: r.get::<i64, _>("n_received") as u64,
        queue_position: r.get::<Option<i64>, _>("queue_position").map(|p| p as u64),
        outputs: r
            .get::<Option<String>, _>("outputs")
            .and_then(|s| serde_json::from_str::<Vec<(String, u64, String)>>(&s).ok())
            .unwrap_or_default()
            .into_iter()
            .map(|(path, size, sha256)| ArtifactRow {
                path,
                size,
                sha256,
                kind: "output".into(),
            })
            .collect(),
    }
}

pub async fn job_detail(db: &Db, id: &str) -> Result<Option<JobDetail>, sqlx::Error> {
    let row = sqlx::query(&format!("{} WHERE j.id = $1", detail_select(db)))
        .bind(id)
        .fetch_optional(&db.pool)
        .await?;
    Ok(row.as_ref().map(detail_from_row))
}

pub async fn job(db: &Db, id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE id = $1")
        .bind(id)
        .fetch_optional(&db.pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

/// Newest first; `before` is the (created_at, id) of the last job of the previous page.
pub async fn list_jobs(
    db: &Db,
    states: &[JobState],
    before: Option<(i64, String)>,
    limit: u32,
) -> Result<Vec<JobDetail>, sqlx::Error> {
    let mut sql = format!("{} WHERE 1 = 1", detail_select(db));
    if !states.is_empty() {
        let list: Vec<String> = states.iter().map(|s| format!("'{}'", s.as_str())).collect();
        sql += &format!(" AND j.state IN ({})", list.join(", "));
    }
    if before.is_some() {
        sql += " AND (j.created_at < ? OR (j.created_at = ? AND j.id < ?))";
    }
    sql += " ORDER BY j.created_at DESC, j.id DESC LIMIT ?";
    let sql = numbered(&sql);
    let mut q = sqlx::query(&sql);
    if let Some((t, id)) = &before {
        q = q.bind(*t).bind(*t).bind(id.clone());
    }
    let rows = q.bind(i64::from(limit)).fetch_all(&db.pool).await?;
    Ok(rows.iter().map(detail_from_row).collect())
}

pub struct NewJob<'a> {
    pub id: &'a str,
    pub name: Option<&'a str>,
    pub options: &'a JobOptions,
    pub files: &'a [FileSpec],
    pub max_attempts: u32,
    pub idempotency_key: Option<&'a str>,
    pub request_hash: &'a str,
}

pub async fn insert_job(db: &Db, job: &NewJob<'_>) -> Result<(), sqlx::Error> {
    let now = now_ms();
    let mut tx = db.pool.begin().await?;
    sqlx::query(
        "INSERT INTO jobs (id, name, state, options, idempotency_key, request_hash,
            max_attempts, created_at, updated_at)
         VALUES ($1, $2, 'uploading', $3, $4, $5, $6, $7, $8)",
    )
    .bind(job.id)
    .bind(job.name)
    .bind(serde_json::to_string(job.options).expect("json"))
    .bind(job.idempotency_key)
    .bind(job.request_hash)
    .bind(i64::from(job.max_attempts))
    .bind(now)
    .bind(now)
    .execute(&mut *tx)
    .await?;
    for f in job.files {
        sqlx::query("INSERT INTO job_files (job_id, path, size, sha256) VALUES ($1, $2, $3, $4)")
            .bind(job.id)
            .bind(&f.path)
            .bind(f.size as i64)
            .bind(&f.sha256)
            .execute(&mut *tx)
            .await?;
    }
    event(&mut *tx, job.id, "created").await?;
    tx.commit().await
}

pub async fn job_by_idempotency_key(db: &Db, key: &str) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE idempotency_key = $1")
        .bind(key)
        .fetch_optional(&db.pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

pub async fn delete_job(db: &Db, id: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("DELETE FROM jobs WHERE id = $1")
        .bind(id)
        .execute(&db.pool)
        .await?;
    Ok(r.rows_affected() > 0)
}

/// Jobs that finished (succeeded, failed, canceled) before `before_ms`, oldest first:
/// (id, state, finished_at).
pub async fn finished_before(
    db: &Db,
    before_ms: i64,
) -> Result<Vec<(String, String, i64)>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT id, state, finished_at FROM jobs
         WHERE state IN ('succeeded', 'failed', 'canceled') AND finished_at < $1
         ORDER BY finished_at",
    )
    .bind(before_ms)
    .fetch_all(&db.pool)
    .await?;
    Ok(rows
        .iter()
        .map(|r| (r.get(0), r.get(1), r.get(2)))
        .collect())
}

/// Deletes a job only if it is still finished before `before_ms` (a retry in between wins).
pub async fn delete_finished_job(db: &Db, id: &str, before_ms: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "DELETE FROM jobs WHERE id = $1
         AND state IN ('succeeded', 'failed', 'canceled') AND finished_at < $2",
    )
    .bind(id)
    .bind(before_ms)
    .execute(&db.pool)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// Bytes the jobs hold or will hold on disk: every declared input file (reserved when the
/// job is created) and every stored artifact.
pub async fn bytes_reserved(db: &Db) -> Result<u64, sqlx::Error> {
    let n: i64 = sqlx::query_scalar(
        "SELECT CAST((SELECT COALESCE(SUM(size), 0) FROM job_files)
              + (SELECT COALESCE(SUM(size), 0) FROM artifacts) AS BIGINT)",
    )
    .fetch_one(&db.pool)
    .await?;
    Ok(n.max(0) as u64)
}

/// Held from a quota check to the insert of the job it admitted (`--max-disk-gb`), so two
/// creations cannot both fit into the same free space: on PostgreSQL a transaction holding an
/// advisory lock every replica takes (released when dropped: the transaction rolls back);
/// SQLite has one server, whose own mutex suffices (`None`).
pub async fn quota_lock(
    db: &Db,
) -> Result<Option<sqlx::Transaction<'static, sqlx::Any>>, sqlx::Error> {
    if !db.is_postgres() {
        return Ok(None);
    }
    let mut tx = db.pool.begin().await?;
    sqlx::query("SELECT pg_advisory_xact_lock($1)")
        .bind(QUOTA_LOCK)
        .execute(&mut *tx)
        .await?;
    Ok(Some(tx))
}

/// The advisory lock's key ("comvsquo" in ASCII).
const QUOTA_LOCK: i64 = 0x636f_6d76_7371_756f;

/// Bytes one job's inputs and artifacts hold (for the retention log).
pub async fn job_bytes(db: &Db, id: &str) -> Result<u64, sqlx::Error> {
    let n: i64 = sqlx::query_scalar(
        "SELECT CAST((SELECT COALESCE(SUM(size), 0) FROM job_files WHERE job_id = $1)
              + (SELECT COALESCE(SUM(size), 0) FROM artifacts WHERE job_id = $1) AS BIGINT)",
    )
    .bind(id)
    .fetch_one(&db.pool)
    .await?;
    Ok(n.max(0) as u64)
}

pub async fn all_job_ids(db: &Db) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT id FROM jobs")
        .fetch_all(&db.pool)
        .await
}

pub(super) async fn event<'e, E: sqlx::Executor<'e, Database = sqlx::Any>>(
    ex: E,
    job_id: &str,
    message: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("INSERT INTO job_events (job_id, at, message) VALUES ($1, $2, $3)")
        .bind(job_id)
        .bind(now_ms())
        .bind(message)
        .execute(ex)
        .await?;
    Ok(())
}

pub async fn log_event(db: &Db, job_id: &str, message: &str) -> Result<(), sqlx::Error> {
    event(&db.pool, job_id, message).await
}

pub async fn job_log(db: &Db, job_id: &str) -> Result<Vec<(i64, String)>, sqlx::Error> {
    let rows = sqlx::query("SELECT at, message FROM job_events WHERE job_id = $1 ORDER BY id")
        .bind(job_id)
        .fetch_all(&db.pool)
        .await?;
    Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
}
