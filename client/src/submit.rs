//! `comvs submit`: upload a capture to a comvs-server, commit it, optionally follow the job
//! and download its outputs.
//!
//! The job's `Idempotency-Key` is derived from the capture's file list, checksums and
//! options, so running the same command again after an interruption finds the same job and
//! resumes each file from what the server already has.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use comvs_core::checksum::sha256_file;
use comvs_core::options::{OptionError, PipelineOptions, overrides};
use comvs_core::scene::{Capture, ImageCheck};
use comvs_core::wire::api::{CreateJob, FileSpec, Job, JobOptions, JobState};

use crate::remote::{Remote, RemoteError};

/// Exit status for bad input (an invalid capture or option), as for every `comvs` command.
pub const EXIT_INVALID_INPUT: u8 = 2;

/// The arguments of `comvs submit` (and of the standalone `comvs-submit`).
#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    /// Capture directory.
    pub capture: PathBuf,
    /// Server URL, e.g. http://127.0.0.1:8080.
    #[arg(long, env = "COMVS_SERVER")]
    pub server: String,
    /// Client-scope token.
    #[arg(long, env = "COMVS_TOKEN", hide_env_values = true)]
    pub token: String,
    /// Pipeline option, e.g. `--option preset=fast --option max_size=384`.
    #[arg(long = "option", value_name = "KEY=VALUE")]
    pub options: Vec<String>,
    /// Job name shown in listings (default: the capture folder's name).
    #[arg(long)]
    pub name: Option<String>,
    /// Follow the job's progress until it ends.
    #[arg(long)]
    pub wait: bool,
    /// With --wait: download the outputs (mesh.glb, metrics.json, …) into DIR.
    #[arg(long, requires = "wait")]
    pub out: Option<PathBuf>,
}

fn bar_style(template: &str) -> indicatif::ProgressStyle {
    indicatif::ProgressStyle::with_template(template)
        .expect("template")
        .progress_chars("=> ")
}

/// Parses `KEY=VALUE` pairs into job options (VALUE as JSON, bare words as strings).
pub fn job_options(pairs: &[String]) -> Result<JobOptions, OptionError> {
    let options: JobOptions = overrides::parse_all(pairs)?.into_iter().collect();
    // Checked here too, so a typo fails before the upload rather than on a worker.
    PipelineOptions::from_job_options(&options)?;
    Ok(options)
}

fn print_remote_error(e: &RemoteError) {
    eprintln!("error: {e}");
    if let RemoteError::Api { body: Some(b), .. } = e
        && let Some(problems) = &b.error.problems
    {
        for p in problems {
            eprintln!("  {} [{}]: {}", p.file, p.code, p.message);
        }
    }
}

/// `comvs submit`: returns the exit status (0 success, 2 bad input, 1 anything else).
pub fn run(args: &SubmitArgs) -> ExitCode {
    let SubmitArgs {
        capture,
        server,
        token,
        options,
        name,
        wait,
        out,
    } = args;
    let (capture_dir, wait, name) = (capture.as_path(), *wait, name.clone());
    let options = match job_options(options) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    // Header-level validation here (fast); the server decodes every image on commit.
    let capture = match Capture::open_with(capture_dir, ImageCheck::Header) {
        Ok(c) => c,
        Err(errors) => {
            eprintln!("error: {}: {errors}", capture_dir.display());
            return ExitCode::from(EXIT_INVALID_INPUT);
        }
    };
    let paths = capture.input_files();
    let hash_bar = indicatif::ProgressBar::new(paths.len() as u64)
        .with_style(bar_style("checksums [{bar:40}] {pos}/{len} files"));
    let mut files = Vec::with_capacity(paths.len());
    for p in &paths {
        let full = capture_dir.join(p);
        let spec = std::fs::metadata(&full).and_then(|m| Ok((m.len(), sha256_file(&full)?)));
        match spec {
            Ok((size, sha256)) => files.push(FileSpec {
                path: p.clone(),
                size,
                sha256,
            }),
            Err(e) => {
                eprintln!("error: {}: {e}", full.display());
                return ExitCode::from(EXIT_INVALID_INPUT);
            }
        }
        hash_bar.inc(1);
    }
    hash_bar.finish_and_clear();
    let name = name.or_else(|| {
        std::fs::canonicalize(capture_dir)
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
    });
    let req = CreateJob {
        name,
        options,
        files,
        max_attempts: None,
    };
    let key =
        comvs_core::checksum::sha256_hex(serde_json::to_string(&req).expect("json").as_bytes());
    let remote = Remote::new(server, token);
    let job = match remote.create_job(&req, &key) {
        Ok(j) => j,
        Err(e) => {
            print_remote_error(&e);
            return ExitCode::FAILURE;
        }
    };
    println!("job {}", job.id);
    if job.state == JobState::Uploading
        && let Err(e) = upload(&remote, &job, &req.files, capture_dir)
    {
        print_remote_error(&e);
        return ExitCode::FAILURE;
    }
    let job = if job.state == JobState::Uploading {
        match remote.commit(&job.id) {
            Ok(j) => j,
            Err(e) => {
                print_remote_error(&e);
                return if e.status() == Some(422) {
                    ExitCode::from(EXIT_INVALID_INPUT)
                } else {
                    ExitCode::FAILURE
                };
            }
        }
    } else {
        job
    };
    println!("committed: {}", job.state);
    if !wait {
        return ExitCode::SUCCESS;
    }
    let job = match follow(&remote, &job.id) {
        Ok(j) => j,
        Err(e) => {
            print_remote_error(&e);
            return ExitCode::FAILURE;
        }
    };
    if let Some(dir) = out {
        for a in &job.outputs {
            // Output names come from the server: never written outside DIR on its say-so.
            let dest = match comvs_core::paths::join_inside(dir, &a.path) {
                Ok(d) => d,
                Err(why) => {
                    eprintln!("error: the server named an output {:?}: {why}", a.path);
                    return ExitCode::FAILURE;
                }
            };
            match remote.download(&a.url, &dest) {
                Ok(n) => println!("downloaded {} ({n} bytes)", dest.display()),
                Err(e) => {
                    print_remote_error(&e);
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    match job.state {
        JobState::Succeeded => {
            println!("job {} succeeded", job.id);
            ExitCode::SUCCESS
        }
        s => {
            let why = job
                .error
                .as_ref()
                .map(|e| format!(": {} ({})", e.message, e.code))
                .unwrap_or_default();
            eprintln!("job {} {s}{why}", job.id);
            ExitCode::FAILURE
        }
    }
}

fn upload(remote: &Remote, job: &Job, files: &[FileSpec], root: &Path) -> Result<(), RemoteError> {
    let total: u64 = files.iter().map(|f| f.size).sum();
    let bar = indicatif::ProgressBar::new(total).with_style(bar_style(
        "upload [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} (eta {eta})",
    ));
    for f in files {
        // A request cut off a moment ago may still be finishing on the server
        // (`upload_in_progress`): wait for it, then resume from what it kept.
        let mut tries = 0;
        loop {
            let (offset, complete) = remote.upload_offset(&job.id, &f.path)?;
            if complete {
                bar.inc(f.size);
                break;
            }
            let before = bar.position();
            bar.inc(offset);
            let file = root.join(&f.path);
            match remote.upload_file(&job.id, &f.path, &file, f.size, offset, &mut |n| bar.inc(n)) {
                Ok(()) => break,
                // A dropped connection (or a 409 the server sent before reading our body,
                // which arrives as one) loses nothing: ask for the offset again and resume.
                Err(e)
                    if (e.code() == Some("upload_in_progress")
                        || matches!(e, RemoteError::Transport(_)))
                        && tries < 50 =>
                {
                    tries += 1;
                    bar.set_position(before);
                    std::thread::sleep(Duration::from_millis(200));
                }
                Err(e) => return Err(e),
            }
        }
    }
    bar.finish_and_clear();
    println!("uploaded {} files ({total} bytes)", files.len());
    Ok(())
}

/// Polls the job until it ends, showing stage and progress.
fn follow(remote: &Remote, id: &str) -> Result<Job, RemoteError> {
    let bar = indicatif::ProgressBar::new(1000).with_style(bar_style(
        "{prefix:>9} [{bar:40}] {percent:>3}%  {msg}  {elapsed_precise}",
    ));
    let mut failures = 0;
    let started = Instant::now();
    loop {
        match remote.job(id) {
            Ok(job) => {
                failures = 0;
                let prefix = match (job.state, &job.stage) {
                    (JobState::Running, Some(s)) => s.clone(),
                    (s, _) => s.to_string(),
                };
                bar.set_prefix(prefix);
                let msg = match (job.state, job.queue_position) {
                    (JobState::Queued, Some(p)) => format!("{p} job(s) ahead"),
                    _ => job.message.clone().unwrap_or_default(),
                };
                bar.set_message(msg);
                bar.set_position((job.progress * 1000.0) as u64);
                if job.state.is_terminal() {
                    bar.finish_and_clear();
                    tracing::info!(seconds = started.elapsed().as_secs_f64(), "job ended");
                    return Ok(job);
                }
            }
            Err(e @ RemoteError::Transport(_)) if failures < 30 => {
                failures += 1;
                tracing::warn!("{e}; retrying");
            }
            Err(e) => return Err(e),
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}
