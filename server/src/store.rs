//! The job store: SQLite in WAL mode through sqlx, migrations from `migrations/` applied at
//! start-up. All SQL lives here; state changes go through [`crate::lifecycle::next`] and are
//! compare-and-set updates on the job's current state, so concurrent requests cannot race a
//! job into a state the machine does not allow.

use std::str::FromStr;
use std::time::Duration;

use comvs_core::wire::api::{FileSpec, JobOptions, JobState};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};

use crate::lifecycle::{self, Event, InvalidTransition};

pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Opens (creating if needed) the database and applies pending migrations.
pub async fn open(path: &std::path::Path) -> Result<SqlitePool, sqlx::Error> {
    let options = SqliteConnectOptions::from_str(&format!("sqlite://{}", path.display()))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        // WAL + NORMAL: a committed transaction survives a process crash; a power loss may
        // lose the last ones but never corrupts the database.
        .synchronous(SqliteSynchronous::Normal)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?;
    // A damaged database is refused at start-up, before it can serve wrong answers.
    let check: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_all(&pool)
        .await?;
    if check != ["ok"] {
        return Err(sqlx::Error::Protocol(format!(
            "{}: the SQLite integrity check failed: {}",
            path.display(),
            check.join("; ")
        )));
    }
    MIGRATOR.run(&pool).await?;
    Ok(pool)
}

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

fn job_from_row(r: &sqlx::sqlite::SqliteRow) -> JobRow {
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

// One statement per job view: GET /v1/jobs/{id} is what dashboards poll.
const DETAIL_SELECT: &str = "SELECT j.*,
    (SELECT COUNT(*) FROM job_files f WHERE f.job_id = j.id) AS n_files,
    (SELECT COUNT(*) FROM job_files f WHERE f.job_id = j.id AND f.complete = 1) AS n_complete,
    (SELECT COALESCE(SUM(size), 0) FROM job_files f WHERE f.job_id = j.id) AS n_bytes,
    (SELECT COALESCE(SUM(received), 0) FROM job_files f WHERE f.job_id = j.id) AS n_received,
    CASE WHEN j.state = 'queued' THEN
        (SELECT COUNT(*) FROM jobs q WHERE q.state = 'queued'
           AND (q.queued_at < j.queued_at OR (q.queued_at = j.queued_at AND q.id < j.id)))
    END AS queue_position,
    (SELECT json_group_array(json_array(a.path, a.size, a.sha256)) FROM
        (SELECT path, size, sha256 FROM artifacts WHERE job_id = j.id AND kind = 'output'
         ORDER BY path) a) AS outputs
    FROM jobs j";

fn detail_from_row(r: &sqlx::sqlite::SqliteRow) -> JobDetail {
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

pub async fn job_detail(pool: &SqlitePool, id: &str) -> Result<Option<JobDetail>, sqlx::Error> {
    let row = sqlx::query(&format!("{DETAIL_SELECT} WHERE j.id = ?"))
        .bind(id)
        .fetch_optional(pool)
        .await?;
    Ok(row.as_ref().map(detail_from_row))
}

pub async fn job(pool: &SqlitePool, id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

/// Newest first; `before` is the (created_at, id) of the last job of the previous page.
pub async fn list_jobs(
    pool: &SqlitePool,
    states: &[JobState],
    before: Option<(i64, String)>,
    limit: u32,
) -> Result<Vec<JobDetail>, sqlx::Error> {
    let mut sql = format!("{DETAIL_SELECT} WHERE 1 = 1");
    if !states.is_empty() {
        let list: Vec<String> = states.iter().map(|s| format!("'{}'", s.as_str())).collect();
        sql += &format!(" AND j.state IN ({})", list.join(", "));
    }
    if before.is_some() {
        sql += " AND (j.created_at < ? OR (j.created_at = ? AND j.id < ?))";
    }
    sql += " ORDER BY j.created_at DESC, j.id DESC LIMIT ?";
    let mut q = sqlx::query(&sql);
    if let Some((t, id)) = &before {
        q = q.bind(*t).bind(*t).bind(id.clone());
    }
    let rows = q.bind(i64::from(limit)).fetch_all(pool).await?;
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

pub async fn insert_job(pool: &SqlitePool, job: &NewJob<'_>) -> Result<(), sqlx::Error> {
    let now = now_ms();
    let mut tx = pool.begin().await?;
    sqlx::query(
        "INSERT INTO jobs (id, name, state, options, idempotency_key, request_hash,
            max_attempts, created_at, updated_at)
         VALUES (?, ?, 'uploading', ?, ?, ?, ?, ?, ?)",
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
        sqlx::query("INSERT INTO job_files (job_id, path, size, sha256) VALUES (?, ?, ?, ?)")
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

pub async fn job_by_idempotency_key(
    pool: &SqlitePool,
    key: &str,
) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE idempotency_key = ?")
        .bind(key)
        .fetch_optional(pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

pub async fn delete_job(pool: &SqlitePool, id: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("DELETE FROM jobs WHERE id = ?")
        .bind(id)
        .execute(pool)
        .await?;
    Ok(r.rows_affected() > 0)
}

/// Jobs that finished (succeeded, failed, canceled) before `before_ms`, oldest first:
/// (id, state, finished_at).
pub async fn finished_before(
    pool: &SqlitePool,
    before_ms: i64,
) -> Result<Vec<(String, String, i64)>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT id, state, finished_at FROM jobs
         WHERE state IN ('succeeded', 'failed', 'canceled') AND finished_at < ?
         ORDER BY finished_at",
    )
    .bind(before_ms)
    .fetch_all(pool)
    .await?;
    Ok(rows
        .iter()
        .map(|r| (r.get(0), r.get(1), r.get(2)))
        .collect())
}

/// Deletes a job only if it is still finished before `before_ms` (a retry in between wins).
pub async fn delete_finished_job(
    pool: &SqlitePool,
    id: &str,
    before_ms: i64,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "DELETE FROM jobs WHERE id = ?
         AND state IN ('succeeded', 'failed', 'canceled') AND finished_at < ?",
    )
    .bind(id)
    .bind(before_ms)
    .execute(pool)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// Bytes the jobs hold or will hold on disk: every declared input file (reserved when the
/// job is created) and every stored artifact.
pub async fn bytes_reserved(pool: &SqlitePool) -> Result<u64, sqlx::Error> {
    let n: i64 = sqlx::query_scalar(
        "SELECT (SELECT COALESCE(SUM(size), 0) FROM job_files)
              + (SELECT COALESCE(SUM(size), 0) FROM artifacts)",
    )
    .fetch_one(pool)
    .await?;
    Ok(n.max(0) as u64)
}

/// Bytes one job's inputs and artifacts hold (for the retention log).
pub async fn job_bytes(pool: &SqlitePool, id: &str) -> Result<u64, sqlx::Error> {
    let n: i64 = sqlx::query_scalar(
        "SELECT (SELECT COALESCE(SUM(size), 0) FROM job_files WHERE job_id = ?1)
              + (SELECT COALESCE(SUM(size), 0) FROM artifacts WHERE job_id = ?1)",
    )
    .bind(id)
    .fetch_one(pool)
    .await?;
    Ok(n.max(0) as u64)
}

pub async fn all_job_ids(pool: &SqlitePool) -> Result<Vec<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT id FROM jobs")
        .fetch_all(pool)
        .await
}

async fn event<'e, E: sqlx::SqliteExecutor<'e>>(
    ex: E,
    job_id: &str,
    message: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query("INSERT INTO job_events (job_id, at, message) VALUES (?, ?, ?)")
        .bind(job_id)
        .bind(now_ms())
        .bind(message)
        .execute(ex)
        .await?;
    Ok(())
}

pub async fn log_event(pool: &SqlitePool, job_id: &str, message: &str) -> Result<(), sqlx::Error> {
    event(pool, job_id, message).await
}

pub async fn job_log(pool: &SqlitePool, job_id: &str) -> Result<Vec<(i64, String)>, sqlx::Error> {
    let rows = sqlx::query("SELECT at, message FROM job_events WHERE job_id = ? ORDER BY id")
        .bind(job_id)
        .fetch_all(pool)
        .await?;
    Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
}

// ---- files -----------------------------------------------------------------------------

#[derive(Debug, Clone)]
pub struct FileRow {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub received: u64,
    pub complete: bool,
}

fn file_from_row(r: &sqlx::sqlite::SqliteRow) -> FileRow {
    FileRow {
        path: r.get("path"),
        size: r.get::<i64, _>("size") as u64,
        sha256: r.get("sha256"),
        received: r.get::<i64, _>("received") as u64,
        complete: r.get::<i64, _>("complete") != 0,
    }
}

pub async fn files(pool: &SqlitePool, job_id: &str) -> Result<Vec<FileRow>, sqlx::Error> {
    let rows = sqlx::query("SELECT * FROM job_files WHERE job_id = ? ORDER BY path")
        .bind(job_id)
        .fetch_all(pool)
        .await?;
    Ok(rows.iter().map(file_from_row).collect())
}

pub async fn file(
    pool: &SqlitePool,
    job_id: &str,
    path: &str,
) -> Result<Option<FileRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM job_files WHERE job_id = ? AND path = ?")
        .bind(job_id)
        .bind(path)
        .fetch_optional(pool)
        .await?;
    Ok(row.as_ref().map(file_from_row))
}

pub async fn set_file_received(
    pool: &SqlitePool,
    job_id: &str,
    path: &str,
    received: u64,
    complete: bool,
) -> Result<(), sqlx::Error> {
    sqlx::query("UPDATE job_files SET received = ?, complete = ? WHERE job_id = ? AND path = ?")
        .bind(received as i64)
        .bind(i64::from(complete))
        .bind(job_id)
        .bind(path)
        .execute(pool)
        .await?;
    Ok(())
}

// ---- artifacts -------------------------------------------------------------------------

#[derive(Debug, Clone)]
pub struct ArtifactRow {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub kind: String,
}

pub async fn artifacts(
    pool: &SqlitePool,
    job_id: &str,
    kind: Option<&str>,
) -> Result<Vec<ArtifactRow>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT path, size, sha256, kind FROM artifacts
         WHERE job_id = ? AND (? IS NULL OR kind = ?) ORDER BY path",
    )
    .bind(job_id)
    .bind(kind)
    .bind(kind)
    .fetch_all(pool)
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

pub async fn artifact_exists(
    pool: &SqlitePool,
    job_id: &str,
    path: &str,
) -> Result<bool, sqlx::Error> {
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM artifacts WHERE job_id = ? AND path = ?")
        .bind(job_id)
        .bind(path)
        .fetch_one(pool)
        .await?;
    Ok(n > 0)
}

pub async fn upsert_artifact(
    pool: &SqlitePool,
    job_id: &str,
    path: &str,
    size: u64,
    sha256: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query(
        "INSERT INTO artifacts (job_id, path, size, sha256, created_at) VALUES (?, ?, ?, ?, ?)
         ON CONFLICT (job_id, path) DO UPDATE SET size = excluded.size,
            sha256 = excluded.sha256, created_at = excluded.created_at",
    )
    .bind(job_id)
    .bind(path)
    .bind(size as i64)
    .bind(sha256)
    .bind(now_ms())
    .execute(pool)
    .await?;
    Ok(())
}

/// Marks uploaded artifacts as `kind`; returns the paths that were never uploaded.
pub async fn mark_artifacts(
    pool: &SqlitePool,
    job_id: &str,
    paths: &[String],
    kind: &str,
) -> Result<Vec<String>, sqlx::Error> {
    let mut missing = Vec::new();
    for p in paths {
        let r = sqlx::query("UPDATE artifacts SET kind = ? WHERE job_id = ? AND path = ?")
            .bind(kind)
            .bind(job_id)
            .bind(p)
            .execute(pool)
            .await?;
        if r.rows_affected() == 0 {
            missing.push(p.clone());
        }
    }
    Ok(missing)
}

// ---- state changes ---------------------------------------------------------------------

#[derive(Debug, thiserror::Error)]
pub enum TransitionError {
    #[error("no such job")]
    NotFound,
    #[error(transparent)]
    Invalid(#[from] InvalidTransition),
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// Extra column assignments that go with a transition.
#[derive(Default)]
pub struct Changes {
    pub sets: Vec<(&'static str, Value)>,
}

pub enum Value {
    Int(Option<i64>),
    Text(Option<String>),
}

impl Changes {
    pub fn int(mut self, col: &'static str, v: Option<i64>) -> Self {
        self.sets.push((col, Value::Int(v)));
        self
    }
    pub fn text(mut self, col: &'static str, v: Option<String>) -> Self {
        self.sets.push((col, Value::Text(v)));
        self
    }
}

/// Applies `event` to the job if its state (and, when given, its lease) is still what the
/// caller saw; returns the new state.
pub async fn transition(
    pool: &SqlitePool,
    id: &str,
    event: Event,
    expect_lease: Option<&str>,
    changes: Changes,
    log: &str,
) -> Result<JobState, TransitionError> {
    for _ in 0..8 {
        let job = job(pool, id).await?.ok_or(TransitionError::NotFound)?;
        let to = lifecycle::next(job.state, event)?;
        let now = now_ms();
        let mut sql = String::from("UPDATE jobs SET state = ?, updated_at = ?");
        for (col, _) in &changes.sets {
            sql += &format!(", {col} = ?");
        }
        if to == JobState::Queued {
            sql += ", queued_at = COALESCE(queued_at, ?)";
        }
        if to.is_terminal() {
            sql += ", finished_at = ?";
        }
        sql += " WHERE id = ? AND state = ?";
        if expect_lease.is_some() {
            sql += " AND lease_id = ?";
        }
        let mut q = sqlx::query(&sql).bind(to.as_str()).bind(now);
        for (_, v) in &changes.sets {
            q = match v {
                Value::Int(i) => q.bind(*i),
                Value::Text(t) => q.bind(t.clone()),
            };
        }
        if to == JobState::Queued {
            q = q.bind(now);
        }
        if to.is_terminal() {
            q = q.bind(now);
        }
        q = q.bind(id).bind(job.state.as_str());
        if let Some(l) = expect_lease {
            q = q.bind(l);
        }
        if q.execute(pool).await?.rows_affected() == 1 {
            event_msg(pool, id, &format!("{} -> {to}: {log}", job.state)).await?;
            return Ok(to);
        }
        if let Some(l) = expect_lease
            && job.lease_id.as_deref() != Some(l)
        {
            return Err(TransitionError::Invalid(InvalidTransition {
                from: job.state,
                verb: "update (lease lost)",
            }));
        }
        // The state moved under us: re-read and re-check.
    }
    Err(TransitionError::Db(sqlx::Error::Protocol(
        "job state kept changing".into(),
    )))
}

async fn event_msg(pool: &SqlitePool, id: &str, message: &str) -> Result<(), sqlx::Error> {
    event(pool, id, message).await
}

/// Hands the oldest eligible queued job to `worker`: one atomic statement.
pub async fn claim_next(
    pool: &SqlitePool,
    lease_id: &str,
    worker: &str,
    ttl_ms: i64,
) -> Result<Option<JobRow>, sqlx::Error> {
    debug_assert_eq!(
        lifecycle::next(JobState::Queued, Event::Lease),
        Ok(JobState::Running)
    );
    let now = now_ms();
    let row = sqlx::query(
        "UPDATE jobs SET state = 'running', lease_id = ?, lease_worker = ?,
            lease_expires_at = ?, attempt = attempt + 1, progress = 0, message = NULL,
            error_code = NULL, error_message = NULL,
            started_at = COALESCE(started_at, ?), updated_at = ?
         WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND not_before <= ?
                     ORDER BY queued_at, id LIMIT 1)
           AND state = 'queued'
         RETURNING *",
    )
    .bind(lease_id)
    .bind(worker)
    .bind(now + ttl_ms)
    .bind(now)
    .bind(now)
    .bind(now)
    .fetch_optional(pool)
    .await?;
    let job = row.as_ref().map(job_from_row);
    if let Some(j) = &job {
        event(
            pool,
            &j.id,
            &format!(
                "queued -> running: attempt {} leased to worker {worker}",
                j.attempt
            ),
        )
        .await?;
    }
    Ok(job)
}

/// Gives every running lease until `until_ms` at least (start-up: while the server was down
/// no worker could send a heartbeat, so a lease must not expire for that). Returns how many.
pub async fn extend_running_leases(pool: &SqlitePool, until_ms: i64) -> Result<u64, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET lease_expires_at = ?1
         WHERE state = 'running' AND lease_id IS NOT NULL AND lease_expires_at < ?1",
    )
    .bind(until_ms)
    .execute(pool)
    .await?;
    Ok(r.rows_affected())
}

/// The running (or canceled-while-running) job holding `lease_id`.
pub async fn job_by_lease(
    pool: &SqlitePool,
    lease_id: &str,
) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE lease_id = ?")
        .bind(lease_id)
        .fetch_optional(pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

/// Records a heartbeat; false if the lease is no longer held by a running job.
pub async fn heartbeat(
    pool: &SqlitePool,
    lease_id: &str,
    ttl_ms: i64,
    stage: &str,
    progress: f64,
    message: Option<&str>,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let r = sqlx::query(
        "UPDATE jobs SET lease_expires_at = ?, stage = ?, progress = ?, message = ?,
            updated_at = ?
         WHERE lease_id = ? AND state = 'running' AND lease_expires_at >= ?",
    )
    .bind(now + ttl_ms)
    .bind(stage)
    .bind(progress)
    .bind(message)
    .bind(now)
    .bind(lease_id)
    .bind(now)
    .execute(pool)
    .await?;
    Ok(r.rows_affected() == 1)
}

/// Running jobs whose lease expired before `now`.
pub async fn expired_leases(pool: &SqlitePool, now: i64) -> Result<Vec<JobRow>, sqlx::Error> {
    let rows = sqlx::query("SELECT * FROM jobs WHERE state = 'running' AND lease_expires_at < ?")
        .bind(now)
        .fetch_all(pool)
        .await?;
    Ok(rows.iter().map(job_from_row).collect())
}

pub async fn set_checkpoint(
    pool: &SqlitePool,
    lease_id: &str,
    stage: &str,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET checkpoint_stage = ?, updated_at = ? WHERE lease_id = ? AND state = 'running'",
    )
    .bind(stage)
    .bind(now_ms())
    .bind(lease_id)
    .execute(pool)
    .await?;
    Ok(r.rows_affected() == 1)
}

pub async fn state_counts(pool: &SqlitePool) -> Result<Vec<(String, i64)>, sqlx::Error> {
    let rows = sqlx::query("SELECT state, COUNT(*) FROM jobs GROUP BY state")
        .fetch_all(pool)
        .await?;
    Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
}

// ---- workers and tokens ----------------------------------------------------------------

pub async fn register_worker(
    pool: &SqlitePool,
    id: &str,
    name: &str,
    version: Option<&str>,
    gpu: Option<&str>,
    token_hash: &str,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query(
        "INSERT INTO workers (id, name, version, gpu, token_hash, registered_at, last_seen_at)
         VALUES (?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(id)
    .bind(name)
    .bind(version)
    .bind(gpu)
    .bind(token_hash)
    .bind(now)
    .bind(now)
    .execute(pool)
    .await?;
    Ok(())
}

/// The hash of the token that registered worker `id`: `None` when there is no such worker,
/// `Some(None)` for a worker registered before workers were bound to tokens.
pub async fn worker_token(
    pool: &SqlitePool,
    id: &str,
) -> Result<Option<Option<String>>, sqlx::Error> {
    sqlx::query_scalar("SELECT token_hash FROM workers WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await
}

/// The hash of the token behind the worker that holds `lease` (see [`worker_token`]); `None`
/// when no job carries that lease.
pub async fn lease_token(
    pool: &SqlitePool,
    lease: &str,
) -> Result<Option<Option<String>>, sqlx::Error> {
    sqlx::query_scalar(
        "SELECT w.token_hash FROM jobs j LEFT JOIN workers w ON w.id = j.lease_worker
         WHERE j.lease_id = ?",
    )
    .bind(lease)
    .fetch_optional(pool)
    .await
}

pub async fn touch_worker(pool: &SqlitePool, id: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query("UPDATE workers SET last_seen_at = ? WHERE id = ?")
        .bind(now_ms())
        .bind(id)
        .execute(pool)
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
pub async fn list_workers(pool: &SqlitePool, limit: i64) -> Result<Vec<WorkerRow>, sqlx::Error> {
    let rows = sqlx::query(
        "SELECT w.id, w.name, w.version, w.gpu, w.registered_at,
                MAX(w.last_seen_at, COALESCE(j.updated_at, 0)) AS seen, j.id AS job_id, j.stage
         FROM workers w LEFT JOIN jobs j ON j.lease_worker = w.id AND j.state = 'running'
         ORDER BY seen DESC, w.id LIMIT ?",
    )
    .bind(limit)
    .fetch_all(pool)
    .await?;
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

pub async fn worker_count(pool: &SqlitePool) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar("SELECT COUNT(*) FROM workers")
        .fetch_one(pool)
        .await
}

pub async fn insert_token(
    pool: &SqlitePool,
    hash: &str,
    scope: &str,
    name: Option<&str>,
) -> Result<(), sqlx::Error> {
    sqlx::query("INSERT INTO tokens (hash, scope, name, created_at) VALUES (?, ?, ?, ?)")
        .bind(hash)
        .bind(scope)
        .bind(name)
        .bind(now_ms())
        .execute(pool)
        .await?;
    Ok(())
}

pub async fn token_scope(pool: &SqlitePool, hash: &str) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar("SELECT scope FROM tokens WHERE hash = ?")
        .bind(hash)
        .fetch_optional(pool)
        .await
}
