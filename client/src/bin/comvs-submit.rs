//! `comvs-submit`: `comvs submit` on its own, for machines that only send captures to a
//! comvs-server and have no GPU stack (it never links wgpu).

use std::process::ExitCode;

use clap::Parser;
use comvs_client::submit::{self, SubmitArgs};

/// Upload a capture to a comvs-server as a new job (resuming an interrupted upload of the
/// same capture and options), commit it, and with --wait follow it to the end and download
/// its outputs. Exit status 0 only if the job succeeded (without --wait: if it was queued),
/// 2 for an invalid capture or option.
#[derive(Parser)]
#[command(name = "comvs-submit", version)]
struct Cli {
    #[command(flatten)]
    submit: SubmitArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    submit::run(&cli.submit)
}
