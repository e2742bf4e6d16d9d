//! The service end to end with real processes: server, workers, the pipeline, and
//! `comvs submit`'s upload/commit/follow/download code.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::Proc;

const CLIENT: &str = "e2e-client";
const WORKER: &str = "e2e-worker";

/// Starts the server on a free port; returns it and its URL.
fn server(data: &Path, extra: &[&str]) -> (Proc, String) {
    common::server(data, "127.0.0.1:0", (CLIENT, WORKER), extra)
}

fn worker(url: &str, work: &Path, log: &Path) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_e2e-worker"))
        .args([
            "--server", url, "--token", WORKER, "--wait-s", "2", "--name", "e2e",
        ])
        .arg("--work-dir")
        .arg(work)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap();
    Proc(child)
}

fn get(url: &str, path: &str) -> (u16, Vec<u8>) {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let mut r = agent
        .get(format!("{url}{path}"))
        .header("Authorization", format!("Bearer {CLIENT}"))
        .call()
        .unwrap();
    let mut body = Vec::new();
    std::io::Read::read_to_end(&mut r.body_mut().as_reader(), &mut body).unwrap();
    (r.status().as_u16(), body)
}

fn job(url: &str, id: &str) -> Value {
    let (status, body) = get(url, &format!("/v1/jobs/{id}"));
    assert_eq!(status, 200);
    serde_json::from_slice(&body).unwrap()
}

fn only_job(url: &str) -> Value {
    let (_, body) = get(url, "/v1/jobs");
    let list: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(list["jobs"].as_array().unwrap().len(), 1, "{list}");
    list["jobs"][0].clone()
}

fn wait_for(secs: u64, what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(
            t.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The full method on the sample, shortened: 40 training iterations with PatchMatch rounds
/// after iterations 10, 20 and 30 (each followed by a training checkpoint).
fn options() -> Vec<String> {
    [
        "preset=quick",
        "max_size=128",
        "train.iterations=40",
        "train.loss.patchmatch_from=10",
        "train.refine.every=10",
        "train.refine.until=30",
        "train.log_every=5",
    ]
    .map(String::from)
    .into()
}

/// `comvs submit` of the bundled sample with the test options.
fn submit(url: &str, wait: bool, out: Option<PathBuf>) -> ExitCode {
    comvs_client::submit::run(&comvs_client::submit::SubmitArgs {
        capture: sample(),
        server: url.to_owned(),
        token: CLIENT.to_owned(),
        options: options(),
        name: None,
        wait,
        out,
    })
}

fn sample() -> PathBuf {
    comvs_core::testing::sample()
}

#[test]
fn a_capture_goes_from_upload_to_a_downloadable_mesh_and_survives_a_server_restart() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let (srv, url) = server(&data, &[]);
    let _w = worker(
        &url,
        &tmp.path().join("work"),
        &tmp.path().join("worker.log"),
    );
    let out = tmp.path().join("out");
    let code = submit(&url, true, Some(out.clone()));
    let log = std::fs::read_to_string(tmp.path().join("worker.log")).unwrap_or_default();
    assert_eq!(code, ExitCode::SUCCESS, "worker log:\n{log}");
    let glb = std::fs::read(out.join("mesh.glb")).unwrap();
    assert_eq!(&glb[..4], b"glTF");
    let metrics: Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    assert!(metrics["faces"].as_u64().unwrap() > 100, "{metrics}");
    assert_eq!(metrics["method"], "full");
    assert_eq!(metrics["mvs"]["views"], 13);
    assert_eq!(metrics["train"]["refinement"].as_array().unwrap().len(), 3);
    assert!(
        metrics["fuse"]["points_fused"].as_u64().unwrap() > 100,
        "{metrics}"
    );
    assert!(
        std::fs::read_to_string(out.join("log.txt"))
            .unwrap()
            .contains("MVS done")
    );
    let j = only_job(&url);
    assert_eq!(
        (j["state"].as_str(), j["attempt"].as_u64()),
        (Some("succeeded"), Some(1))
    );
    // The last checkpoint: the graph-cut mesh the refinement starts from.
    assert_eq!(j["checkpoint"], "mesh");

    // Submitting the same capture and options again finds the same job (idempotency key).
    let again = submit(&url, false, None);
    assert_eq!(again, ExitCode::SUCCESS);
    only_job(&url);

    // SIGKILL the server and start it again on the same data directory.
    drop(srv);
    let (_srv, url) = server(&data, &[]);
    let j2 = job(&url, j["id"].as_str().unwrap());
    assert_eq!(j2["state"], "succeeded");
    assert_eq!(j2["outputs"], j["outputs"]);
    let (status, body) = get(
        &url,
        j["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["path"] == "mesh.glb")
            .unwrap()["url"]
            .as_str()
            .unwrap(),
    );
    assert_eq!((status, body), (200, glb));
}

/// Processes whose command line mentions `needle`.
fn processes_mentioning(needle: &str) -> usize {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains(needle))
                .unwrap_or(false)
        })
        .count()
}

#[test]
fn a_worker_killed_mid_job_is_replaced_after_its_lease_expires() {
    let tmp = tempfile::tempdir().unwrap();
    let (_srv, url) = server(
        &tmp.path().join("data"),
        &[
            "--lease-ttl-s",
            "3",
            "--retry-backoff-s",
            "0.2",
            "--max-attempts",
            "5",
        ],
    );
    let work_a = tmp.path().join("work-a");
    let mut a = worker(&url, &work_a, &tmp.path().join("a.log"));
    let code = submit(&url, false, None);
    assert_eq!(code, ExitCode::SUCCESS);
    let id = only_job(&url)["id"].as_str().unwrap().to_owned();
    // Mid-training, after the first PatchMatch round (iteration 10) and its checkpoint.
    wait_for(300, "worker A mid-training", || {
        let j = job(&url, &id);
        let iteration = j["message"]
            .as_str()
            .and_then(|m| m.strip_prefix("iter "))
            .and_then(|m| m.split('/').next())
            .and_then(|n| n.parse::<u32>().ok());
        j["state"] == "running" && j["stage"] == "train" && iteration.is_some_and(|i| i >= 15)
    });
    a.0.kill().unwrap(); // SIGKILL
    a.0.wait().unwrap();
    // The pipeline child dies with it (parent-death signal): nothing keeps writing.
    let needle = work_a.to_string_lossy().into_owned();
    wait_for(10, "the orphaned pipeline to exit", || {
        processes_mentioning(&needle) == 0
    });
    wait_for(30, "the lease to expire", || {
        job(&url, &id)["state"] == "queued"
    });
    let j = job(&url, &id);
    assert_eq!(j["error"]["code"], "lease_expired", "{j}");
    let _b = worker(&url, &tmp.path().join("work-b"), &tmp.path().join("b.log"));
    wait_for(300, "worker B to finish", || {
        let s = job(&url, &id)["state"].clone();
        assert_ne!(s, "failed", "{}", job(&url, &id));
        s == "succeeded"
    });
    // At least the second attempt (a loaded machine may delay a heartbeat past the short
    // test TTL and cost one more), which went on from a refinement round's checkpoint
    // instead of training from the start.
    let j = job(&url, &id);
    assert!(j["attempt"].as_u64().unwrap() >= 2, "{j}");
    let resumed = j["metrics"]["train"]["resumed_from"].as_u64();
    assert!(
        resumed.is_some_and(|i| i >= 10),
        "training resumed from {resumed:?}: {}",
        j["metrics"]["train"]
    );
    assert!(
        j["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["path"] == "mesh.glb"),
        "{j}"
    );
}

#[test]
fn a_stalled_worker_whose_lease_was_taken_over_is_fenced_and_stops() {
    let tmp = tempfile::tempdir().unwrap();
    let (_srv, url) = server(
        &tmp.path().join("data"),
        &[
            "--lease-ttl-s",
            "3",
            "--retry-backoff-s",
            "0.2",
            "--max-attempts",
            "5",
        ],
    );
    let a_log = tmp.path().join("a.log");
    let a = worker(&url, &tmp.path().join("work-a"), &a_log);
    let code = submit(&url, false, None);
    assert_eq!(code, ExitCode::SUCCESS);
    let id = only_job(&url)["id"].as_str().unwrap().to_owned();
    wait_for(120, "worker A running", || {
        job(&url, &id)["state"] == "running"
    });
    // Freeze worker A (its heartbeats stop); the lease expires and worker B takes the job.
    let pid = a.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-STOP", &pid])
            .status()
            .unwrap()
            .success()
    );
    wait_for(30, "the lease to expire", || {
        job(&url, &id)["attempt"] == 1 && job(&url, &id)["state"] == "queued"
    });
    let _b = worker(&url, &tmp.path().join("work-b"), &tmp.path().join("b.log"));
    wait_for(60, "worker B to take over", || {
        job(&url, &id)["attempt"].as_u64().unwrap() >= 2
    });
    // A wakes up: its next heartbeat is refused and it drops the job.
    assert!(
        Command::new("kill")
            .args(["-CONT", &pid])
            .status()
            .unwrap()
            .success()
    );
    wait_for(60, "worker A to notice", || {
        std::fs::read_to_string(&a_log)
            .unwrap_or_default()
            .contains("outcome=Lost")
    });
    wait_for(300, "worker B to finish", || {
        job(&url, &id)["state"] == "succeeded"
    });
    let j = job(&url, &id);
    assert!(j["attempt"].as_u64().unwrap() >= 2, "{j}");
}
