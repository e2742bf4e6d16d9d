//! State changes (compare-and-set on the current state, and lease) and leases: taking one,
//! heartbeats, expiry, checkpoints.

use comvs_core::wire::api::JobState;
use sqlx::Row;

use super::jobs::{JobRow, event, job, job_from_row};
use super::{Db, Dialect, now_ms, numbered};
use crate::lifecycle::{self, Event, InvalidTransition};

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
