//! The worker process: registers with the server, pulls leases (long polling), runs each job
//! in a child process (`comvs-worker run-job`), streams its progress as heartbeats, uploads
//! checkpoints and outputs, and reports completion or failure.
//!
//! The child process is the unit of cancellation and crash isolation: a canceled job or a
//! lost lease kills it at once, a GPU driver crash fails only the attempt, and on Linux the
//! child dies with the worker (so a killed worker leaves no orphan that still writes).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use comvs_core::wire::api::{CheckpointRequest, Complete, Fail, Heartbeat, Lease, RegisterWorker};
use serde::{Deserialize, Serialize};
use tracing::{info, warn};

pub mod cli;

use comvs_core::options::PipelineOptions;
use comvs_core::scene::Capture;

use crate::pipeline::{self, Pipeline, StageId};
use comvs_client::remote::{self, Remote, RemoteError};

/// One line of the child's stdout: what the parent needs to know about the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ChildEvent {
    Progress {
        stage: String,
        fraction: f64,
        message: String,
    },
    Checkpoint {
        stage: String,
        files: Vec<String>,
        /// Taken inside `stage` (see [`pipeline::Event::Checkpoint`]).
        #[serde(default)]
        partial: bool,
    },
    Done {
        outputs: Vec<String>,
        metrics: serde_json::Value,
    },
    Error {
        code: String,
        message: String,
        retryable: bool,
    },
}

/// Exit status of `run-job` for input or option errors (not worth retrying).
pub const EXIT_INVALID: i32 = 2;

/// `comvs-worker run-job`: runs the pipeline and prints [`ChildEvent`]s as JSON lines.
pub fn run_job(capture: &Path, work: &Path, options_json: &str, resume_after: Option<&str>) -> i32 {
    let emit = |e: &ChildEvent| {
        println!("{}", serde_json::to_string(e).expect("json"));
    };
    let error = |code: &str, message: String, retryable: bool| {
        emit(&ChildEvent::Error {
            code: code.into(),
            message,
            retryable,
        });
        if retryable { 1 } else { EXIT_INVALID }
    };
    let options: comvs_core::wire::api::JobOptions = match serde_json::from_str(options_json) {
        Ok(o) => o,
        Err(e) => return error("invalid_options", format!("options: {e}"), false),
    };
    let opts = match PipelineOptions::from_job_options(&options) {
        Ok(o) => o,
        Err(e) => return error("invalid_options", e.to_string(), false),
    };
    let pipeline = Pipeline::reconstruct(&opts);
    let mut resume = match resume_after.map(|s| StageId::parse(s).ok_or(s)) {
        None => None,
        Some(Ok(s)) => Some(s),
        Some(Err(s)) => return error("invalid_checkpoint", format!("unknown stage {s:?}"), false),
    };
    // A checkpoint after the last stage holds no outputs (they are uploaded at the end):
    // run the last stage again.
    let stages: Vec<StageId> = pipeline.stages().collect();
    if resume.is_some() && resume == stages.last().copied() {
        resume = stages.len().checked_sub(2).map(|i| stages[i]);
    }
    let capture = match Capture::open(capture) {
        Ok(c) => c,
        Err(e) => return error("invalid_capture", e.to_string(), false),
    };
    let mut on_event = |e: pipeline::Event| match e {
        pipeline::Event::Progress {
            stage,
            fraction,
            message,
        } => emit(&ChildEvent::Progress {
            stage: stage.name().into(),
            fraction,
            message,
        }),
        pipeline::Event::Checkpoint {
            stage,
            files,
            partial,
        } => emit(&ChildEvent::Checkpoint {
            stage: stage.name().into(),
            files,
            partial,
        }),
    };
    match pipeline.run(&capture, work, resume, &mut on_event) {
        Ok(out) => {
            emit(&ChildEvent::Done {
                outputs: out.files,
                metrics: serde_json::to_value(&out.metrics).expect("json"),
            });
            0
        }
        Err(e) => {
            let code = if e.retryable() {
                "pipeline_failed"
            } else {
                "invalid_input"
            };
            error(code, e.to_string(), e.retryable())
        }
    }
}

#[derive(Debug, Clone)]
pub struct AgentConfig {
    pub server: String,
    pub token: String,
    pub name: String,
    /// Scratch space: one folder per job, removed when the job ends.
    pub work_dir: PathBuf,
    /// Long-poll wait per lease request.
    pub wait_s: f64,
    /// Stop after this many jobs (None: run until killed).
    pub max_jobs: Option<u32>,
}

/// What happened to a lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Succeeded,
    Failed,
    Canceled,
    /// The lease expired or was taken over: the job is someone else's now.
    Lost,
}

const RUNNING: u8 = 0;
const CANCELED: u8 = 1;
const LOST: u8 = 2;

/// Set by SIGTERM / SIGINT: hand the current job back and exit.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    SHUTDOWN.store(true, Ordering::Relaxed);
}

fn install_signal_handlers() {
    #[cfg(unix)]
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
    }
}

/// Runs the worker loop until `max_jobs` are done (or forever).
pub fn run(cfg: &AgentConfig) -> Result<(), String> {
    let gpu = crate::gpu::Gpu::new().map_err(|e| format!("no usable GPU adapter: {e}"))?;
    let adapter = format!("{} ({:?})", gpu.adapter.name, gpu.adapter.device_type);
    drop(gpu);
    let remote = Remote::new(&cfg.server, &cfg.token);
    let register = || -> Result<String, String> {
        let mut delay = Duration::from_millis(500);
        loop {
            match remote.register(&RegisterWorker {
                name: cfg.name.clone(),
                version: Some(env!("CARGO_PKG_VERSION").into()),
                gpu: Some(adapter.clone()),
            }) {
                Ok(w) => return Ok(w.id),
                Err(RemoteError::Transport(e)) => {
                    warn!("server {}: {e}; retrying in {delay:?}", cfg.server);
                    std::thread::sleep(delay);
                    delay = (delay * 2).min(Duration::from_secs(10));
                }
                Err(e) => return Err(format!("cannot register with {}: {e}", cfg.server)),
            }
        }
    };
    install_signal_handlers();
    let mut worker = register()?;
    info!(worker = %worker, server = %cfg.server, %adapter, "worker registered");
    let mut done = 0u32;
    loop {
        if cfg.max_jobs.is_some_and(|m| done >= m) {
            return Ok(());
        }
        if SHUTDOWN.load(Ordering::Relaxed) {
            info!("shutting down");
            return Ok(());
        }
        match remote.lease(&worker, cfg.wait_s) {
            Ok(None) => {}
            Ok(Some(lease)) => {
                info!(job = %lease.job_id, attempt = lease.attempt, "lease taken");
                let outcome = run_lease(cfg, &remote, &lease);
                info!(job = %lease.job_id, ?outcome, "lease ended");
                done += 1;
            }
            Err(e) if e.status() == Some(404) => {
                // The server forgot us (e.g. a fresh data directory): register again.
                worker = register()?;
            }
            Err(e @ RemoteError::Api { .. }) if matches!(e.status(), Some(401 | 403)) => {
                return Err(format!("{}: {e}", cfg.server));
            }
            Err(e) => {
                warn!("lease request failed: {e}; retrying");
                std::thread::sleep(Duration::from_secs(2));
            }
        }
    }
}

#[derive(Debug, Clone, Default)]
struct Status {
    stage: String,
    progress: f64,
    message: Option<String>,
}

/// The quickest a changed progress is sent again.
const PROGRESS_EVERY: Duration = Duration::from_secs(1);

/// Sends heartbeats until `finished`; sets `flag` to CANCELED or LOST when the server says so.
fn heartbeats(
    remote: &Remote,
    lease: &Lease,
    status: &Mutex<Status>,
    flag: &AtomicU8,
    finished: &AtomicBool,
) {
    // Keep-alive at the server's period; a change of stage or progress goes out sooner
    // (at most once a second) so a dashboard sees the job move, not one step per period.
    let period = Duration::from_secs_f64(lease.heartbeat_s.max(0.1));
    let eager = PROGRESS_EVERY.min(period);
    let mut last = Instant::now();
    let mut sent: Option<(String, u32)> = None;
    while !finished.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
        let s = status.lock().expect("status").clone();
        let shown = (
            s.stage.clone(),
            (s.progress.clamp(0.0, 1.0) * 1000.0).round() as u32,
        );
        let due =
            last.elapsed() >= period || (sent.as_ref() != Some(&shown) && last.elapsed() >= eager);
        if !due {
            continue;
        }
        last = Instant::now();
        sent = Some(shown);
        let hb = Heartbeat {
            stage: if s.stage.is_empty() {
                "starting".into()
            } else {
                s.stage
            },
            progress: s.progress.clamp(0.0, 1.0),
            message: s.message,
        };
        match remote.heartbeat(&lease.lease_id, &hb) {
            Ok(r) if r.cancel => {
                flag.store(CANCELED, Ordering::Relaxed);
                return;
            }
            Ok(_) => {}
            Err(e) if e.code() == Some("lease_lost") => {
                flag.store(LOST, Ordering::Relaxed);
                return;
            }
            Err(e) => warn!(job = %lease.job_id, "heartbeat failed: {e}"),
        }
    }
}

fn run_lease(cfg: &AgentConfig, remote: &Remote, lease: &Lease) -> Outcome {
    // The job directory is removed afterwards: its name must be one plain component.
    let dir = match comvs_core::paths::join_inside(&cfg.work_dir, &lease.job_id) {
        Ok(d) if !lease.job_id.contains('/') => d,
        _ => {
            let message = format!("job id {:?} is not a plain file name", lease.job_id);
            return report_failure(remote, lease, "invalid_input", message, false);
        }
    };
    let status = Mutex::new(Status {
        stage: "download".into(),
        ..Default::default()
    });
    let flag = AtomicU8::new(RUNNING);
    let finished = AtomicBool::new(false);
    let outcome = std::thread::scope(|s| {
        s.spawn(|| heartbeats(remote, lease, &status, &flag, &finished));
        let o = work_on(remote, lease, &dir, &status, &flag);
        finished.store(true, Ordering::Relaxed);
        o
    });
    let _ = std::fs::remove_dir_all(&dir);
    outcome
}

/// Reports a failure unless the lease is gone; returns the outcome.
fn report_failure(
    remote: &Remote,
    lease: &Lease,
    code: &str,
    message: String,
    retryable: bool,
) -> Outcome {
    warn!(job = %lease.job_id, code, retryable, "attempt failed: {message}");
    match remote.fail(
        &lease.lease_id,
        &Fail {
            code: code.into(),
            message,
            retryable,
        },
    ) {
        Ok(_) => Outcome::Failed,
        Err(e) if e.code() == Some("lease_lost") => Outcome::Lost,
        Err(e) => {
            warn!(job = %lease.job_id, "cannot report the failure: {e}");
            Outcome::Failed
        }
    }
}

/// How long a transfer is retried through a server outage before the attempt gives up.
const RETRY_FOR: Duration = Duration::from_secs(120);

/// Whether a failed call may work when repeated: the server unreachable or answering 5xx
/// (restarting, overloaded, disk full). 4xx answers — a lost lease included — are final.
fn transient(e: &RemoteError) -> bool {
    match e {
        RemoteError::Transport(_) => true,
        RemoteError::Api { status, .. } => *status >= 500,
        RemoteError::Io { .. } => false,
    }
}

/// Runs `call` until it succeeds, fails for good, the lease is stopped, or `budget` has
/// passed, waiting 0.5 s, 1 s, 2 s … (at most 8 s) between tries: a short server outage
/// costs a pause, not the attempt. Every call retried here is idempotent (downloads,
/// artifact PUTs, completion).
fn with_retry<T>(
    what: &str,
    flag: &AtomicU8,
    budget: Duration,
    mut call: impl FnMut() -> Result<T, RemoteError>,
) -> Result<T, RemoteError> {
    let start = Instant::now();
    let mut delay = Duration::from_millis(500);
    loop {
        match call() {
            Err(e)
                if transient(&e) && start.elapsed() + delay < budget && stopped(flag).is_none() =>
            {
                warn!("{what}: {e}; retrying in {delay:?}");
                std::thread::sleep(delay);
                delay = (delay * 2).min(Duration::from_secs(8));
            }
            r => return r,
        }
    }
}

fn stopped(flag: &AtomicU8) -> Option<Outcome> {
    match flag.load(Ordering::Relaxed) {
        CANCELED => Some(Outcome::Canceled),
        LOST => Some(Outcome::Lost),
        _ => None,
    }
}

fn lost_or(e: RemoteError, other: impl FnOnce(RemoteError) -> Outcome) -> Outcome {
    if e.code() == Some("lease_lost") {
        Outcome::Lost
    } else {
        other(e)
    }
}

fn work_on(
    remote: &Remote,
    lease: &Lease,
    dir: &Path,
    status: &Mutex<Status>,
    flag: &AtomicU8,
) -> Outcome {
    let _ = std::fs::remove_dir_all(dir);
    let input = dir.join("input");
    let work = dir.join("work");
    if let Err(e) = std::fs::create_dir_all(&input).and_then(|_| std::fs::create_dir_all(&work)) {
        return report_failure(
            remote,
            lease,
            "worker_io",
            format!("{}: {e}", dir.display()),
            true,
        );
    }
    // Inputs, then the checkpoint to resume from.
    let total: u64 = lease.files.iter().map(|f| f.size).sum::<u64>().max(1);
    let mut fetched = 0u64;
    let fetch =
        |url: String, spec: &comvs_core::wire::api::FileSpec, dir: &Path| -> Result<(), Outcome> {
            if let Some(o) = stopped(flag) {
                return Err(o);
            }
            // The server checks paths too; a worker still never writes outside its job directory
            // on a lease's say-so.
            let dest = comvs_core::paths::join_inside(dir, &spec.path).map_err(|why| {
                report_failure(
                    remote,
                    lease,
                    "invalid_input",
                    format!("file path {:?}: {why}", spec.path),
                    false,
                )
            })?;
            with_retry(&format!("download {}", spec.path), flag, RETRY_FOR, || {
                remote.download(&url, &dest)
            })
            .map_err(|e| {
                lost_or(e, |e| {
                    report_failure(remote, lease, "download_failed", e.to_string(), true)
                })
            })?;
            let sha = comvs_core::checksum::sha256_file(&dest).unwrap_or_default();
            if sha != spec.sha256 {
                return Err(report_failure(
                    remote,
                    lease,
                    "download_failed",
                    format!("{}: checksum mismatch after download", spec.path),
                    true,
                ));
            }
            Ok(())
        };
    for f in &lease.files {
        let url = format!(
            "/v1/leases/{}/files/{}",
            lease.lease_id,
            remote::url_path(&f.path)
        );
        if let Err(o) = fetch(url, f, &input) {
            return o;
        }
        fetched += f.size;
        let mut s = status.lock().expect("status");
        s.message = Some(format!(
            "downloading inputs {:.0}%",
            100.0 * fetched as f64 / total as f64
        ));
    }
    let mut resume = None;
    if let Some(cp) = &lease.checkpoint {
        for f in &cp.files {
            let url = format!(
                "/v1/leases/{}/artifacts/{}",
                lease.lease_id,
                remote::url_path(&f.path)
            );
            if let Err(o) = fetch(url, f, &work) {
                return o;
            }
        }
        info!(job = %lease.job_id, stage = %cp.stage, "resuming from checkpoint");
        // An empty stage: only a partial checkpoint of the first stage, which finds it.
        resume = (!cp.stage.is_empty()).then(|| cp.stage.clone());
    }

    let log_path = dir.join("log.txt");
    let mut child = match spawn_child(&input, &work, lease, resume.as_deref(), &log_path) {
        Ok(c) => c,
        Err(e) => return report_failure(remote, lease, "worker_spawn", e, true),
    };
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel::<ChildEvent>();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            match serde_json::from_str::<ChildEvent>(&line) {
                Ok(e) => {
                    if tx.send(e).is_err() {
                        break;
                    }
                }
                Err(_) => info!("pipeline: {line}"),
            }
        }
    });
    let mut done = None;
    let mut error = None;
    let kill = |child: &mut Child| {
        let _ = child.kill();
        let _ = child.wait();
    };
    loop {
        if let Some(o) = stopped(flag) {
            kill(&mut child);
            return o;
        }
        if SHUTDOWN.load(Ordering::Relaxed) {
            // Give the job back now rather than let its lease run out.
            kill(&mut child);
            return report_failure(
                remote,
                lease,
                "worker_shutdown",
                "the worker was stopped while running this job".into(),
                true,
            );
        }
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(ChildEvent::Progress {
                stage,
                fraction,
                message,
            }) => {
                let mut s = status.lock().expect("status");
                s.stage = stage;
                s.progress = fraction;
                s.message = Some(message);
            }
            Ok(ChildEvent::Checkpoint {
                stage,
                files,
                partial,
            }) => {
                if files.is_empty() {
                    continue;
                }
                let up = files
                    .iter()
                    .try_for_each(|f| remote.upload_artifact(&lease.lease_id, f, &work.join(f)));
                let up = up.and_then(|_| {
                    remote.checkpoint(
                        &lease.lease_id,
                        &CheckpointRequest {
                            stage: stage.clone(),
                            files,
                            partial,
                        },
                    )
                });
                match up {
                    Ok(()) => info!(job = %lease.job_id, %stage, "checkpoint saved"),
                    Err(e) if e.code() == Some("lease_lost") => {
                        kill(&mut child);
                        return Outcome::Lost;
                    }
                    // A missing checkpoint only costs a retry its head start.
                    Err(e) => warn!(job = %lease.job_id, %stage, "checkpoint not saved: {e}"),
                }
            }
            Ok(ChildEvent::Done { outputs, metrics }) => done = Some((outputs, metrics)),
            Ok(ChildEvent::Error {
                code,
                message,
                retryable,
            }) => error = Some((code, message, retryable)),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    let exit = child.wait();
    let _ = reader.join();
    if let Some(o) = stopped(flag) {
        return o;
    }
    // The log is an output whether the attempt worked or not.
    let upload = |name: &str, file: &Path| {
        with_retry(&format!("upload {name}"), flag, RETRY_FOR, || {
            remote.upload_artifact(&lease.lease_id, name, file)
        })
    };
    let log_up = upload("log.txt", &log_path);
    match (done, exit) {
        (Some((mut outputs, metrics)), Ok(st)) if st.success() => {
            for f in &outputs {
                if let Err(e) = upload(f, &work.join(f)) {
                    return lost_or(e, |e| {
                        report_failure(remote, lease, "upload_failed", e.to_string(), true)
                    });
                }
            }
            if log_up.is_ok() {
                outputs.push("log.txt".into());
            }
            let complete = Complete {
                outputs,
                metrics: Some(metrics),
            };
            match with_retry("complete", flag, RETRY_FOR, || {
                remote.complete(&lease.lease_id, &complete)
            }) {
                Ok(_) => Outcome::Succeeded,
                Err(e) => lost_or(e, |e| {
                    warn!(job = %lease.job_id, "cannot report completion: {e}");
                    Outcome::Failed
                }),
            }
        }
        (_, exit) => {
            let (code, message, retryable) = error.unwrap_or_else(|| {
                let how = match exit {
                    Ok(st) => st.to_string(),
                    Err(e) => e.to_string(),
                };
                (
                    "worker_crash".into(),
                    format!("the pipeline process ended without a result ({how}); see log.txt"),
                    true,
                )
            });
            report_failure(remote, lease, &code, message, retryable)
        }
    }
}

fn spawn_child(
    input: &Path,
    work: &Path,
    lease: &Lease,
    resume: Option<&str>,
    log_path: &Path,
) -> Result<Child, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find own executable: {e}"))?;
    let log =
        std::fs::File::create(log_path).map_err(|e| format!("{}: {e}", log_path.display()))?;
    let mut cmd = Command::new(exe);
    cmd.arg("run-job")
        .arg("--capture")
        .arg(input)
        .arg("--work")
        .arg(work)
        .arg("--options")
        .arg(serde_json::to_string(&lease.options).expect("json"));
    if let Some(r) = resume {
        cmd.arg("--resume-after").arg(r);
    }
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", "info");
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log));
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; it only asks the kernel to SIGKILL the child
        // when this process dies, so a killed worker leaves no orphan pipeline behind.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
    }
    cmd.spawn()
        .map_err(|e| format!("cannot start the pipeline process: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real server that is not there yet: the first calls find the port closed, then it
    /// starts listening and answers; the call is retried through the gap.
    #[test]
    fn transfers_are_retried_through_a_short_outage() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let server = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1200));
            let listener = std::net::TcpListener::bind(("127.0.0.1", port)).unwrap();
            let (mut tcp, _) = listener.accept().unwrap();
            use std::io::{Read, Write};
            let mut buf = [0u8; 4096];
            let _ = tcp.read(&mut buf).unwrap();
            let body = b"hello";
            write!(
                tcp,
                "HTTP/1.1 200 OK\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                body.len()
            )
            .unwrap();
            tcp.write_all(body).unwrap();
        });
        let remote = Remote::new(&format!("http://127.0.0.1:{port}"), "t");
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("f.bin");
        let flag = AtomicU8::new(0);
        let mut tries = 0;
        let n = with_retry("download", &flag, Duration::from_secs(20), || {
            tries += 1;
            remote.download("/f", &dest)
        })
        .unwrap();
        server.join().unwrap();
        assert_eq!((n, std::fs::read(&dest).unwrap()), (5, b"hello".to_vec()));
        assert!(tries >= 2, "{tries} tries");
        // A final answer (4xx) is not retried; neither is anything after the budget.
        let mut tries = 0;
        let e = with_retry("x", &flag, Duration::from_secs(20), || -> Result<(), _> {
            tries += 1;
            Err(RemoteError::Api {
                status: 409,
                code: "lease_lost".into(),
                message: String::new(),
                body: None,
            })
        })
        .unwrap_err();
        assert_eq!((tries, e.code()), (1, Some("lease_lost")));
        let mut tries = 0;
        let _ = with_retry(
            "y",
            &flag,
            Duration::from_millis(100),
            || -> Result<(), _> {
                tries += 1;
                Err(RemoteError::Transport("down".into()))
            },
        );
        assert_eq!(tries, 1);
    }
}
