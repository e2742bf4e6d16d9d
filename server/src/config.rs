//! Server configuration (flags and `COMVS_*` environment variables, see `cli.rs`).

use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct Config {
    /// Holds `comvs.db` (unless `database` says otherwise) and `jobs/{id}/…` (inputs,
    /// artifacts).
    pub data_dir: PathBuf,
    /// The job store (`--database`): `sqlite://PATH` or `postgres://…`; `None`: SQLite in
    /// the data directory.
    pub database: Option<String>,
    /// Where the files live (`--artifacts`): `None`, under the data directory's `jobs/`;
    /// `s3://BUCKET[/PREFIX]`, in an S3-compatible object store (see `objects.rs`).
    pub artifacts: Option<String>,
    /// Tokens given on the command line (one-machine set-ups); kept hashed in memory.
    pub client_tokens: Vec<String>,
    pub worker_tokens: Vec<String>,
    /// A lease expires this long after its last heartbeat.
    pub lease_ttl: Duration,
    /// Attempts per job before it fails for good (a job may override it, up to this).
    pub max_attempts: u32,
    /// Delay before a failed attempt is retried; doubles with each attempt, capped at 1 h.
    pub retry_backoff: Duration,
    /// Largest single file accepted (413 beyond).
    pub max_file_size: u64,
    /// Most files one job may declare.
    pub max_files: usize,
    /// Longest a lease request waits for a job (long polling).
    pub max_lease_wait: Duration,
    /// Quota on the data directory (`--max-disk-gb`): the job store plus every job's declared
    /// inputs and stored artifacts. A job whose declared files would go beyond it is refused
    /// (507) at creation, before any byte is written; `None`: only the disk limits.
    pub max_disk_bytes: Option<u64>,
    /// Finished jobs (succeeded, failed, canceled) are deleted, files and all, this long
    /// after they finished (`--retain-days`); `None`: kept until deleted.
    pub retain: Option<Duration>,
    /// Unknown tokens one client address may present per minute before every request from it
    /// is refused (429) for the rest of that minute; 0: no limit.
    pub auth_failures_per_minute: u32,
}

impl Config {
    pub fn new(data_dir: impl Into<PathBuf>) -> Self {
        Self {
            data_dir: data_dir.into(),
            database: None,
            artifacts: None,
            client_tokens: Vec::new(),
            worker_tokens: Vec::new(),
            lease_ttl: Duration::from_secs(60),
            max_attempts: 3,
            retry_backoff: Duration::from_secs(10),
            max_file_size: 16 << 30,
            max_files: 100_000,
            max_lease_wait: Duration::from_secs(60),
            max_disk_bytes: None,
            retain: None,
            auth_failures_per_minute: 30,
        }
    }

    /// The SQLite file in the data directory (the default store).
    pub fn database_path(&self) -> PathBuf {
        self.data_dir.join("comvs.db")
    }

    /// Where the job store lives: `--database`, or the SQLite file in the data directory.
    pub fn database_url(&self) -> String {
        self.database
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", self.database_path().display()))
    }

    /// The SQLite file the store uses, if it is one (it counts towards the disk quota).
    pub fn sqlite_path(&self) -> Option<PathBuf> {
        match &self.database {
            None => Some(self.database_path()),
            Some(url) => url
                .strip_prefix("sqlite://")
                .or_else(|| url.strip_prefix("sqlite:"))
                .map(|p| PathBuf::from(p.split('?').next().unwrap_or(p))),
        }
    }

    pub fn jobs_dir(&self) -> PathBuf {
        self.data_dir.join("jobs")
    }

    /// Backoff before attempt `attempt + 1` after `attempt` attempts.
    pub fn backoff(&self, attempt: u32) -> Duration {
        let factor = 1u32 << attempt.saturating_sub(1).min(16);
        (self.retry_backoff * factor).min(Duration::from_secs(3600))
    }
}
