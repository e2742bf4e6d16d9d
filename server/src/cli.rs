//! Command line of `comvs-server`: serve (the default) and `token create`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

use crate::api::auth::{Scope, hash_token, new_token};
use crate::config::Config;

#[derive(Parser)]
#[command(
    name = "comvs-server",
    version,
    about = "CoMVS-GS job-queue service: HTTP API, SQLite or PostgreSQL job store, worker leases",
    long_about = "CoMVS-GS job-queue service: HTTP API, SQLite or PostgreSQL job store, worker \
        leases.\n\n\
        `comvs-server --data DIR --listen ADDR` serves the API; every flag can also be set \
        with the COMVS_* environment variable shown. Workers connect with \
        `comvs-worker --server URL --token T`."
)]
struct Cli {
    /// Data directory: the job database (comvs.db) and every job's files.
    #[arg(long, env = "COMVS_DATA", global = true, default_value = "comvs-data")]
    data: PathBuf,
    /// The job store: `sqlite://PATH` or `postgres://USER:PASSWORD@HOST:PORT/DATABASE` (the
    /// database must exist; several servers may share it). Default: `DATA/comvs.db`.
    #[arg(long, env = "COMVS_DATABASE", global = true)]
    database: Option<String>,
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    serve: ServeArgs,
}

#[derive(clap::Args)]
struct ServeArgs {
    /// Where captures, checkpoints and results live: `DATA/jobs/` (default) or an
    /// S3-compatible object store, `s3://BUCKET[/PREFIX]`, which several servers may share.
    /// Endpoint and credentials come from the standard `AWS_*` variables
    /// (`AWS_ENDPOINT_URL`, `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`).
    #[arg(long, env = "COMVS_ARTIFACTS")]
    artifacts: Option<String>,
    /// Address to listen on (port 0 picks a free port; the chosen one is printed).
    #[arg(long, env = "COMVS_LISTEN", default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// A client-scope token accepted as is (one-machine set-ups; repeatable).
    #[arg(long, env = "COMVS_CLIENT_TOKEN", value_delimiter = ',')]
    client_token: Vec<String>,
    /// A worker-scope token accepted as is (repeatable).
    #[arg(long, env = "COMVS_WORKER_TOKEN", value_delimiter = ',')]
    worker_token: Vec<String>,
    /// Seconds after the last heartbeat before a lease expires and its job is re-queued.
    #[arg(long, env = "COMVS_LEASE_TTL_S", default_value_t = 60.0)]
    lease_ttl_s: f64,
    /// Attempts per job before it fails for good.
    #[arg(long, env = "COMVS_MAX_ATTEMPTS", default_value_t = 3)]
    max_attempts: u32,
    /// Seconds before a failed attempt is retried (doubling per attempt, at most 1 h).
    #[arg(long, env = "COMVS_RETRY_BACKOFF_S", default_value_t = 10.0)]
    retry_backoff_s: f64,
    /// Largest accepted file in bytes.
    #[arg(long, env = "COMVS_MAX_FILE_SIZE", default_value_t = 16 << 30)]
    max_file_size: u64,
    /// Most files per job.
    #[arg(long, env = "COMVS_MAX_FILES", default_value_t = 100_000)]
    max_files: usize,
    /// Quota on the data directory in GB (10⁹ bytes): the job store plus every job's declared
    /// inputs and stored artifacts. Jobs that would go beyond it are refused with 507 when
    /// created, before any upload starts. Unlimited when not given.
    #[arg(long, env = "COMVS_MAX_DISK_GB")]
    max_disk_gb: Option<f64>,
    /// Delete finished jobs (succeeded, failed, canceled) and their files this many days after
    /// they finished (fractions allowed); each deletion is logged. Kept forever when not given.
    #[arg(long, env = "COMVS_RETAIN_DAYS")]
    retain_days: Option<f64>,
    /// Unknown tokens one client address may present per minute; beyond, every request from
    /// it gets 429 until the minute is over (0: no limit). Behind a reverse proxy all clients
    /// share the proxy's address.
    #[arg(long, env = "COMVS_AUTH_FAILURES_PER_MINUTE", default_value_t = 30)]
    auth_failures_per_minute: u32,
}

#[derive(Subcommand)]
enum Command {
    /// Manage bearer tokens (stored hashed in the data directory's database).
    Token {
        #[command(subcommand)]
        command: TokenCommand,
    },
}

#[derive(Subcommand)]
enum TokenCommand {
    /// Create a token and print it (only its hash is stored: keep the printed value).
    Create {
        #[arg(long, value_parser = ["client", "worker"])]
        scope: String,
        /// A label for the token, e.g. the machine or person using it.
        #[arg(long)]
        name: Option<String>,
    },
}

/// `--max-disk-gb` in bytes.
fn disk_quota(gb: f64) -> Result<u64, String> {
    if gb.is_finite() && gb > 0.0 && gb < 1e9 {
        Ok((gb * 1e9) as u64)
    } else {
        Err(format!("--max-disk-gb: {gb} is not a size in GB (> 0)"))
    }
}

/// `--retain-days` as a duration.
fn retention(days: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(days * 86_400.0)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("--retain-days: {days} is not a number of days (> 0)"))
}

/// A database URL as shown in messages: without its password.
fn shown_url(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let user = &url[scheme + 3..at];
            let user = user.split(':').next().unwrap_or(user);
            format!("{}{user}:***{}", &url[..scheme + 3], &url[at..])
        }
        _ => url.to_owned(),
    }
}

fn seconds(name: &str, s: f64) -> Result<Duration, String> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| format!("--{name}: {s} is not a duration in seconds"))
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,sqlx=warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("tokio runtime");
    let result = runtime.block_on(async move {
        match cli.command {
            Some(Command::Token {
                command: TokenCommand::Create { scope, name },
            }) => create_token(cli.data, cli.database, &scope, name.as_deref()).await,
            None => serve(cli.data, cli.database, cli.serve).await,
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

async fn create_token(
    data: PathBuf,
    database: Option<String>,
    scope: &str,
    name: Option<&str>,
) -> Result<(), String> {
    let scope = Scope::parse(scope).expect("clap checked the scope");
    tokio::fs::create_dir_all(&data)
        .await
        .map_err(|e| format!("{}: {e}", data.display()))?;
    let mut config = Config::new(data);
    config.database = database;
    let pool = crate::store::open_url(&config.database_url())
        .await
        .map_err(|e| format!("{}: {e}", shown_url(&config.database_url())))?;
    let token = new_token();
    crate::store::insert_token(&pool, &hash_token(&token), scope.as_str(), name)
        .await
        .map_err(|e| e.to_string())?;
    println!("{token}");
    Ok(())
}

async fn serve(data: PathBuf, database: Option<String>, args: ServeArgs) -> Result<(), String> {
    let mut config = Config::new(data);
    config.database = database;
    config.artifacts = args.artifacts;
    config.client_tokens = args.client_token;
    config.worker_tokens = args.worker_token;
    config.lease_ttl = seconds("lease-ttl-s", args.lease_ttl_s)?;
    config.retry_backoff = seconds("retry-backoff-s", args.retry_backoff_s)?;
    config.max_attempts = args.max_attempts.max(1);
    config.max_file_size = args.max_file_size;
    config.max_files = args.max_files;
    config.max_disk_bytes = args.max_disk_gb.map(disk_quota).transpose()?;
    config.retain = args.retain_days.map(retention).transpose()?;
    config.auth_failures_per_minute = args.auth_failures_per_minute;
    if config.lease_ttl < Duration::from_millis(500) {
        return Err("--lease-ttl-s: at least 0.5 s".into());
    }
    let data_dir = config.data_dir.clone();
    let store = match &config.database {
        Some(url) => shown_url(url),
        None => data_dir.display().to_string(),
    };
    let state = crate::open(config)
        .await
        .map_err(|e| format!("{store}: {e}"))?;
    let listener = tokio::net::TcpListener::bind(args.listen)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.listen))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(data = %data_dir.display(), "serving on http://{addr}");
    // Scripts and tests read the chosen address from this line.
    println!("listening on http://{addr}");
    crate::serve(state, listener, shutdown_signal())
        .await
        .map_err(|e| e.to_string())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
    tracing::info!("shutting down");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_and_retention_flags_are_checked() {
        assert_eq!(disk_quota(2.5), Ok(2_500_000_000));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(disk_quota(bad).unwrap_err().contains("--max-disk-gb"));
        }
        assert_eq!(retention(0.5), Ok(Duration::from_secs(43_200)));
        for bad in [0.0, -3.0, f64::NAN, 1e300] {
            assert!(retention(bad).unwrap_err().contains("--retain-days"));
        }
    }

    #[test]
    fn database_passwords_are_not_shown() {
        assert_eq!(
            shown_url("postgres://comvs:s3cret@db:5432/comvs"),
            "postgres://comvs:***@db:5432/comvs"
        );
        assert_eq!(
            shown_url("sqlite:///var/comvs.db"),
            "sqlite:///var/comvs.db"
        );
    }
}
