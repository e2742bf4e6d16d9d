//! Command line of `comvs-worker` (its binary and the end-to-end tests' copy call [`main`]).
//!
//! `comvs-worker --server URL --token T` pulls jobs from the server and runs them; several
//! workers on several machines may serve one server.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

#[derive(Parser)]
#[command(
    name = "comvs-worker",
    version,
    about = "CoMVS-GS worker: pulls reconstruction jobs from a comvs-server and runs them on this machine's GPU"
)]
struct Cli {
    /// Server URL, e.g. http://10.0.0.5:8080.
    #[arg(long, env = "COMVS_SERVER")]
    server: Option<String>,
    /// Worker-scope token (`comvs-server token create --scope worker`).
    #[arg(long, env = "COMVS_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// Name shown in the server's logs (default: the host name).
    #[arg(long, env = "COMVS_WORKER_NAME")]
    name: Option<String>,
    /// Scratch directory for the jobs being run.
    #[arg(long, env = "COMVS_WORK_DIR")]
    work_dir: Option<PathBuf>,
    /// Seconds each lease request waits for a job (long polling).
    #[arg(long, default_value_t = 30.0)]
    wait_s: f64,
    /// Exit after this many jobs.
    #[arg(long)]
    max_jobs: Option<u32>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Internal: run one job's pipeline, printing JSON-line events (started by the worker).
    #[command(hide = true)]
    RunJob {
        #[arg(long)]
        capture: PathBuf,
        #[arg(long)]
        work: PathBuf,
        #[arg(long)]
        options: String,
        #[arg(long)]
        resume_after: Option<String>,
    },
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // A job's log (the run-job child's stderr) is a plain-text file users download.
    let ansi = cli.command.is_none() && std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    if let Some(Command::RunJob {
        capture,
        work,
        options,
        resume_after,
    }) = cli.command
    {
        let code = super::run_job(&capture, &work, &options, resume_after.as_deref());
        return ExitCode::from(code as u8);
    }
    let (Some(server), Some(token)) = (cli.server, cli.token) else {
        eprintln!("error: --server URL and --token T are required (or COMVS_SERVER, COMVS_TOKEN)");
        return ExitCode::from(2);
    };
    let host = std::fs::read_to_string("/etc/hostname")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "worker".into());
    let cfg = super::AgentConfig {
        server,
        token,
        name: cli.name.unwrap_or(host),
        work_dir: cli.work_dir.unwrap_or_else(|| {
            std::env::temp_dir().join(format!("comvs-worker-{}", std::process::id()))
        }),
        wait_s: cli.wait_s,
        max_jobs: cli.max_jobs,
    };
    match super::run(&cfg) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
