//! The HTTP API's request and response bodies (`openapi.yaml` documents the same shapes).
//! The server, the worker process and `comvs submit` all use these definitions.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Lifecycle of a job: `uploading → queued → running → succeeded | failed | canceled`.
/// Retryable failures and expired leases return a running job to `queued`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    Uploading,
    Queued,
    Running,
    Succeeded,
    Failed,
    Canceled,
}

impl JobState {
    pub const ALL: [JobState; 6] = [
        JobState::Uploading,
        JobState::Queued,
        JobState::Running,
        JobState::Succeeded,
        JobState::Failed,
        JobState::Canceled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Uploading => "uploading",
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Canceled => "canceled",
        }
    }

    pub fn parse(s: &str) -> Option<JobState> {
        JobState::ALL.into_iter().find(|j| j.as_str() == s)
    }

    /// No further work happens in these states (a retry starts a new round).
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Canceled
        )
    }
}

impl fmt::Display for JobState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Pipeline options of a job: `{"preset": "fast", "max_size": 384, "mvs.iterations": 3}`.
/// The keys are those of `comvs reconstruct --option KEY=VALUE`.
pub type JobOptions = BTreeMap<String, serde_json::Value>;

/// One file of a capture, declared when the job is created.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSpec {
    /// Path relative to the capture root with `/` separators, e.g. `images/0001.png`.
    pub path: String,
    pub size: u64,
    /// Lower-case hex SHA-256 of the whole file.
    pub sha256: String,
}

/// `POST /v1/jobs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CreateJob {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default)]
    pub options: JobOptions,
    /// Every file of the capture; the job can be committed once all of them are uploaded.
    pub files: Vec<FileSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_attempts: Option<u32>,
}

/// Upload progress of a job's declared files.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UploadSummary {
    pub files: u64,
    pub files_complete: u64,
    pub bytes: u64,
    pub bytes_received: u64,
}

/// One file a job produced, downloadable at `url`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Artifact {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub url: String,
}

/// Error detail, in job views and in every error response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorDetail {
    pub code: String,
    pub message: String,
    /// Capture problems, for `invalid_capture`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub problems: Option<Vec<Problem>>,
}

/// Every error response: `{"error": {"code", "message"}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

/// One capture problem found by validation (the file is relative to the capture root).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Problem {
    pub code: String,
    pub file: String,
    pub message: String,
}

/// A job as clients see it (`GET /v1/jobs/{id}`, list entries, server-sent events).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    pub id: String,
    #[serde(default)]
    pub name: Option<String>,
    pub state: JobState,
    /// Pipeline stage being run (or last run), e.g. `mvs`, `mesh`.
    #[serde(default)]
    pub stage: Option<String>,
    /// Fraction of the whole job done, 0–1.
    pub progress: f64,
    #[serde(default)]
    pub message: Option<String>,
    /// Attempts started so far (1 on the first run).
    pub attempt: u32,
    pub max_attempts: u32,
    /// Jobs ahead of this one in the queue (0 = next), while queued.
    #[serde(default)]
    pub queue_position: Option<u64>,
    /// Last stage whose results are checkpointed; a retry resumes after it.
    #[serde(default)]
    pub checkpoint: Option<String>,
    #[serde(default)]
    pub error: Option<ErrorDetail>,
    pub options: JobOptions,
    pub upload: UploadSummary,
    pub outputs: Vec<Artifact>,
    #[serde(default)]
    pub metrics: Option<serde_json::Value>,
    pub created_at: String,
    pub updated_at: String,
    #[serde(default)]
    pub started_at: Option<String>,
    #[serde(default)]
    pub finished_at: Option<String>,
}

/// `GET /v1/jobs`: one page; pass `next_cursor` as `cursor` for the next.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobList {
    pub jobs: Vec<Job>,
    #[serde(default)]
    pub next_cursor: Option<String>,
}

/// Upload state of one declared file (`GET /v1/jobs/{id}/files`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileStatus {
    pub path: String,
    pub size: u64,
    pub sha256: String,
    pub received: u64,
    pub complete: bool,
}

/// `POST /v1/workers`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegisterWorker {
    pub name: String,
    #[serde(default)]
    pub version: Option<String>,
    /// The GPU adapter the worker runs on, as it reports it.
    #[serde(default)]
    pub gpu: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Worker {
    pub id: String,
}

/// A stage's results saved on the server, to resume from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The last finished stage (resume after it); empty when only a partial checkpoint of
    /// the first stage exists.
    pub stage: String,
    /// Artifact paths (fetch from `/v1/leases/{lease}/artifacts/{path}`).
    pub files: Vec<FileSpec>,
}

/// `POST /v1/workers/{id}/lease` when a job was handed out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lease {
    pub lease_id: String,
    pub job_id: String,
    pub attempt: u32,
    pub options: JobOptions,
    /// The capture's files (fetch from `/v1/leases/{lease}/files/{path}`).
    pub files: Vec<FileSpec>,
    #[serde(default)]
    pub checkpoint: Option<Checkpoint>,
    /// The lease expires this many seconds after the last heartbeat.
    pub ttl_s: f64,
    /// Send heartbeats at least this often.
    pub heartbeat_s: f64,
}

/// `POST /v1/leases/{lease}/heartbeat`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    pub stage: String,
    /// Fraction of the whole job done, 0–1.
    pub progress: f64,
    #[serde(default)]
    pub message: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeartbeatReply {
    /// The job was canceled: stop working on it (nothing more needs reporting).
    pub cancel: bool,
    pub ttl_s: f64,
}

/// `POST /v1/leases/{lease}/checkpoint`: the stage is finished and these uploaded artifacts
/// hold its results.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckpointRequest {
    pub stage: String,
    pub files: Vec<String>,
    /// A checkpoint taken inside `stage` (a trainer's state): its files are kept for a later
    /// attempt, but the job's finished stage does not change, so the retry runs `stage` again
    /// and that stage continues from these files.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub partial: bool,
}

/// `POST /v1/leases/{lease}/complete`: the uploaded artifacts named here are the outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Complete {
    pub outputs: Vec<String>,
    #[serde(default)]
    pub metrics: Option<serde_json::Value>,
}

/// `POST /v1/leases/{lease}/fail`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fail {
    pub code: String,
    pub message: String,
    /// Whether another attempt may succeed (e.g. a crash, not invalid input).
    pub retryable: bool,
}

/// RFC 3339 UTC time (millisecond precision) of a Unix time in milliseconds. Instants
/// outside the years −9999..=9999 (never a real job time) are clamped to that range.
pub fn rfc3339_ms(unix_ms: i64) -> String {
    use time::OffsetDateTime;
    const FORMAT: &[time::format_description::BorrowedFormatItem<'static>] = time::macros::format_description!(
        "[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z"
    );
    let at = OffsetDateTime::from_unix_timestamp_nanos(i128::from(unix_ms) * 1_000_000).unwrap_or(
        if unix_ms < 0 {
            time::PrimitiveDateTime::MIN.assume_utc()
        } else {
            time::PrimitiveDateTime::MAX.assume_utc()
        },
    );
    at.format(FORMAT).expect("a UTC time formats")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_matches_known_instants() {
        assert_eq!(rfc3339_ms(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339_ms(951_782_400_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(rfc3339_ms(1_797_084_001_123), "2026-12-12T14:00:01.123Z");
        assert_eq!(rfc3339_ms(-1), "1969-12-31T23:59:59.999Z");
        assert_eq!(rfc3339_ms(i64::MAX), "9999-12-31T23:59:59.999Z");
    }

    #[test]
    fn states_round_trip() {
        for s in JobState::ALL {
            assert_eq!(JobState::parse(s.as_str()), Some(s));
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{s}\""));
        }
        assert!(JobState::Canceled.is_terminal() && !JobState::Running.is_terminal());
    }
}
