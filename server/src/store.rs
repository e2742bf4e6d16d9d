//! The job store: SQLite in WAL mode (the default, embedded) or PostgreSQL (several server
//! replicas on one database), both through sqlx's `Any` driver, with migrations from
//! `migrations/sqlite/` or `migrations/postgres/` applied at start-up. All SQL lives here,
//! written once with `$N` parameters (both databases take them); the few statements where
//! the dialects differ branch on [`Dialect`]. State changes go through
//! [`crate::lifecycle::next`] and are compare-and-set updates on the job's current state, so
//! concurrent requests (or replicas) cannot race a job into a state the machine does not
//! allow.

use std::str::FromStr;
use std::time::Duration;

use comvs_core::wire::api::{FileSpec, JobOptions, JobState};
use sqlx::any::{AnyPoolOptions, AnyRow};
use sqlx::{AnyPool, Row};

use crate::lifecycle::{self, Event, InvalidTransition};

pub static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");
pub static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Which database a [`Db`] speaks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

/// The job store's connection pool.
#[derive(Debug, Clone)]
pub struct Db {
    pub pool: AnyPool,
    pub dialect: Dialect,
    /// The URL it was opened with (PostgreSQL: the listener for change notices connects to it).
    pub url: String,
}

impl Db {
    pub fn is_postgres(&self) -> bool {
        self.dialect == Dialect::Postgres
    }
}

/// Where the job store lives: `sqlite://PATH` or `postgres://USER:PASS@HOST/DB`.
pub fn dialect_of(url: &str) -> Result<Dialect, sqlx::Error> {
    if url.starts_with("sqlite:") {
        Ok(Dialect::Sqlite)
    } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        Ok(Dialect::Postgres)
    } else {
        Err(sqlx::Error::Configuration(
            format!("--database: {url:?} is neither sqlite://PATH nor postgres://…").into(),
        ))
    }
}

/// Opens the SQLite database at `path` (creating it if needed) and applies pending migrations.
pub async fn open(path: &std::path::Path) -> Result<Db, sqlx::Error> {
    open_url(&format!("sqlite://{}", path.display())).await
}

/// Opens the job store at `url` (a SQLite file is created if needed; a PostgreSQL database
/// must exist) and applies pending migrations.
pub async fn open_url(url: &str) -> Result<Db, sqlx::Error> {
    sqlx::any::install_default_drivers();
    let dialect = dialect_of(url)?;
    let pool = match dialect {
        Dialect::Sqlite => {
            // The file is created (and put in WAL mode, which it keeps) by one plain
            // connection first: the `Any` options cannot say "create if missing".
            use sqlx::{ConnectOptions, Connection};
            sqlx::sqlite::SqliteConnectOptions::from_str(url)?
                .create_if_missing(true)
                .journal_mode(sqlx::sqlite::SqliteJournalMode::Wal)
                .connect()
                .await?
                .close()
                .await?;
            AnyPoolOptions::new()
                .max_connections(8)
                .after_connect(|conn, _| {
                    Box::pin(async move {
                        use sqlx::Executor;
                        // WAL + NORMAL: a committed transaction survives a process crash; a
                        // power loss may lose the last ones but never corrupts the database.
                        conn.execute(
                            "PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;
                             PRAGMA busy_timeout = 10000;",
                        )
                        .await?;
                        Ok(())
                    })
                })
                .connect(url)
                .await?
        }
        Dialect::Postgres => {
            AnyPoolOptions::new()
                .max_connections(16)
                .acquire_timeout(Duration::from_secs(10))
                .connect(url)
                .await?
        }
    };
    let db = Db {
        pool,
        dialect,
        url: url.to_owned(),
    };
    match dialect {
        Dialect::Sqlite => {
            // A damaged database is refused at start-up, before it can serve wrong answers.
            let check: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
                .fetch_all(&db.pool)
                .await?;
            if check != ["ok"] {
                return Err(sqlx::Error::Protocol(format!(
                    "{url}: the SQLite integrity check failed: {}",
                    check.join("; ")
                )));
            }
            SQLITE_MIGRATOR.run(&db.pool).await?;
        }
        Dialect::Postgres => POSTGRES_MIGRATOR.run(&db.pool).await?,
    }
    Ok(db)
}

/// `sql` with its `?` parameters numbered `$1`, `$2`, … (for statements assembled piece by
/// piece; none of ours has a `?` inside a string literal).
fn numbered(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len() + 8);
    let mut n = 0;
    for c in sql.chars() {
        if c == '?' {
            n += 1;
            out += &format!("${n}");
        } else {
            out.push(c);
        }
    }
    out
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

fn job_from_row(r: &AnyRow) -> JobRow {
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

async fn event<'e, E: sqlx::Executor<'e, Database = sqlx::Any>>(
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

// ---- files -----------------------------------------------------------------------------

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

// ---- artifacts -------------------------------------------------------------------------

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
    db: &Db,
    id: &str,
    event: Event,
    expect_lease: Option<&str>,
    changes: Changes,
    log: &str,
) -> Result<JobState, TransitionError> {
    for _ in 0..8 {
        let job = job(db, id).await?.ok_or(TransitionError::NotFound)?;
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
        let sql = numbered(&sql);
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
        if q.execute(&db.pool).await?.rows_affected() == 1 {
            event_msg(db, id, &format!("{} -> {to}: {log}", job.state)).await?;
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

async fn event_msg(db: &Db, id: &str, message: &str) -> Result<(), sqlx::Error> {
    event(&db.pool, id, message).await
}

/// Hands the oldest eligible queued job to `worker`: one atomic statement.
pub async fn claim_next(
    db: &Db,
    lease_id: &str,
    worker: &str,
    ttl_ms: i64,
) -> Result<Option<JobRow>, sqlx::Error> {
    debug_assert_eq!(
        lifecycle::next(JobState::Queued, Event::Lease),
        Ok(JobState::Running)
    );
    let now = now_ms();
    // PostgreSQL: replicas taking leases at once each skip the rows another has locked
    // instead of queueing behind it (and then finding the job taken). SQLite has one writer.
    let lock = match db.dialect {
        Dialect::Sqlite => "",
        Dialect::Postgres => "FOR UPDATE SKIP LOCKED",
    };
    let sql = format!(
        "UPDATE jobs SET state = 'running', lease_id = $1, lease_worker = $2,
            lease_expires_at = $3, attempt = attempt + 1, progress = 0, message = NULL,
            error_code = NULL, error_message = NULL,
            started_at = COALESCE(started_at, $4), updated_at = $5
         WHERE id = (SELECT id FROM jobs WHERE state = 'queued' AND not_before <= $6
                     ORDER BY queued_at, id LIMIT 1 {lock})
           AND state = 'queued'
         RETURNING *"
    );
    let row = sqlx::query(&sql)
        .bind(lease_id)
        .bind(worker)
        .bind(now + ttl_ms)
        .bind(now)
        .bind(now)
        .bind(now)
        .fetch_optional(&db.pool)
        .await?;
    let job = row.as_ref().map(job_from_row);
    if let Some(j) = &job {
        event(
            &db.pool,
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
pub async fn extend_running_leases(db: &Db, until_ms: i64) -> Result<u64, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET lease_expires_at = $1
         WHERE state = 'running' AND lease_id IS NOT NULL AND lease_expires_at < $1",
    )
    .bind(until_ms)
    .execute(&db.pool)
    .await?;
    Ok(r.rows_affected())
}

/// The running (or canceled-while-running) job holding `lease_id`.
pub async fn job_by_lease(db: &Db, lease_id: &str) -> Result<Option<JobRow>, sqlx::Error> {
    let row = sqlx::query("SELECT * FROM jobs WHERE lease_id = $1")
        .bind(lease_id)
        .fetch_optional(&db.pool)
        .await?;
    Ok(row.as_ref().map(job_from_row))
}

/// Records a heartbeat; false if the lease is no longer held by a running job.
pub async fn heartbeat(
    db: &Db,
    lease_id: &str,
    ttl_ms: i64,
    stage: &str,
    progress: f64,
    message: Option<&str>,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let r = sqlx::query(
        "UPDATE jobs SET lease_expires_at = $1, stage = $2, progress = $3, message = $4,
            updated_at = $5
         WHERE lease_id = $6 AND state = 'running' AND lease_expires_at >= $7",
    )
    .bind(now + ttl_ms)
    .bind(stage)
    .bind(progress)
    .bind(message)
    .bind(now)
    .bind(lease_id)
    .bind(now)
    .execute(&db.pool)
    .await?;
    Ok(r.rows_affected() == 1)
}

/// Running jobs whose lease expired before `now`.
pub async fn expired_leases(db: &Db, now: i64) -> Result<Vec<JobRow>, sqlx::Error> {
    let rows = sqlx::query("SELECT * FROM jobs WHERE state = 'running' AND lease_expires_at < $1")
        .bind(now)
        .fetch_all(&db.pool)
        .await?;
    Ok(rows.iter().map(job_from_row).collect())
}

pub async fn set_checkpoint(db: &Db, lease_id: &str, stage: &str) -> Result<bool, sqlx::Error> {
    let r = sqlx::query(
        "UPDATE jobs SET checkpoint_stage = $1, updated_at = $2 WHERE lease_id = $3 AND state = 'running'",
    )
    .bind(stage)
    .bind(now_ms())
    .bind(lease_id)
    .execute(&db.pool)
    .await?;
    Ok(r.rows_affected() == 1)
}

pub async fn state_counts(db: &Db) -> Result<Vec<(String, i64)>, sqlx::Error> {
    let rows = sqlx::query("SELECT state, COUNT(*) FROM jobs GROUP BY state")
        .fetch_all(&db.pool)
        .await?;
    Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
}

// ---- workers and tokens ----------------------------------------------------------------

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
