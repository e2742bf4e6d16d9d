//! Crash consistency of the store (hardening issue, deliverable 2): the server process is
//! SIGKILLed at random moments while clients create jobs, upload their files and commit them
//! and a worker leases and heartbeats. After every restart the server passes its start-up
//! SQLite integrity check (it refuses to start otherwise) and nothing it acknowledged is
//! lost: every job it answered 201 for exists, every file it answered `complete` for is
//! still complete, every commit it answered 200 for is queued or further, every lease it
//! handed out is still the running job's.
//!
//! `COMVS_CRASH_ROUNDS=50 cargo test -p comvs-e2e --test crash -- --nocapture` is the long
//! run; the default is 6 rounds.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use comvs_core::random::Rng;
use serde_json::{Value, json};

const CLIENT: &str = "crash-client";
const WORKER: &str = "crash-worker";

mod common;

/// Starts the server on `port` (0: any) with a lease TTL far beyond the test.
fn server(data: &Path, port: u16) -> (common::Proc, String) {
    common::server(
        data,
        &format!("127.0.0.1:{port}"),
        (CLIENT, WORKER),
        &["--lease-ttl-s", "600"],
    )
}

/// What the server acknowledged.
#[derive(Default)]
struct Acked {
    jobs: BTreeSet<String>,
    files: BTreeSet<(String, String)>,
    committed: BTreeSet<String>,
    /// job → lease id handed to the worker.
    leases: BTreeMap<String, String>,
}

fn sample_request() -> (Value, Vec<(String, Vec<u8>)>) {
    let files = common::sample_files();
    (
        common::create_request(&json!({"preset": "fast", "max_size": 128}), &files),
        files,
    )
}

/// Client: create → upload every file → commit, over and over, recording acknowledgements.
fn client_loop(url: &str, stop: &AtomicBool, acked: &Mutex<Acked>) {
    let (request, files) = sample_request();
    while !stop.load(Ordering::Relaxed) {
        let Some((201, job)) = common::call(
            "POST",
            &format!("{url}/v1/jobs"),
            CLIENT,
            Some(&request),
            None,
        ) else {
            continue;
        };
        let id = job["id"].as_str().unwrap().to_owned();
        acked.lock().unwrap().jobs.insert(id.clone());
        let mut all = true;
        for (path, bytes) in &files {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            match common::call(
                "PUT",
                &format!("{url}/v1/jobs/{id}/files/{path}"),
                CLIENT,
                None,
                Some(bytes.clone()),
            ) {
                Some((200, r)) if r["complete"] == true => {
                    acked
                        .lock()
                        .unwrap()
                        .files
                        .insert((id.clone(), path.clone()));
                }
                _ => {
                    all = false;
                    break;
                }
            }
        }
        if all
            && let Some((200, _)) = common::call(
                "POST",
                &format!("{url}/v1/jobs/{id}/commit"),
                CLIENT,
                Some(&json!({})),
                None,
            )
        {
            acked.lock().unwrap().committed.insert(id);
        }
    }
}

/// Worker: lease queued jobs and heartbeat them, recording the leases handed out.
fn worker_loop(url: &str, stop: &AtomicBool, acked: &Mutex<Acked>) {
    let mut worker = None;
    while !stop.load(Ordering::Relaxed) {
        let Some(w) = worker.clone() else {
            if let Some((201, w)) = common::call(
                "POST",
                &format!("{url}/v1/workers"),
                WORKER,
                Some(&json!({"name": "crash"})),
                None,
            ) {
                worker = w["id"].as_str().map(str::to_owned);
            }
            continue;
        };
        match common::call(
            "POST",
            &format!("{url}/v1/workers/{w}/lease?wait_s=0"),
            WORKER,
            None,
            None,
        ) {
            Some((200, lease)) => {
                let job = lease["job_id"].as_str().unwrap().to_owned();
                let l = lease["lease_id"].as_str().unwrap().to_owned();
                acked.lock().unwrap().leases.insert(job, l.clone());
                let _ = common::call(
                    "POST",
                    &format!("{url}/v1/leases/{l}/heartbeat"),
                    WORKER,
                    Some(&json!({"stage": "mvs", "progress": 0.5})),
                    None,
                );
            }
            Some(_) => std::thread::sleep(Duration::from_millis(20)),
            None => {}
        }
    }
}

fn check(url: &str, acked: &Acked) {
    let rank = |s: &str| match s {
        "uploading" => 0,
        "queued" => 1,
        _ => 2,
    };
    for id in &acked.jobs {
        let (status, job) = common::call("GET", &format!("{url}/v1/jobs/{id}"), CLIENT, None, None)
            .expect("the restarted server answers");
        assert_eq!(status, 200, "acknowledged job {id} lost: {job}");
        let state = job["state"].as_str().unwrap();
        if acked.committed.contains(id) {
            assert!(rank(state) >= 1, "job {id} was committed, is {state}");
        }
        if let Some(lease) = acked.leases.get(id) {
            assert_eq!(
                state, "running",
                "job {id} was leased ({lease}), is {state}"
            );
        }
        let (_, files) = common::call(
            "GET",
            &format!("{url}/v1/jobs/{id}/files"),
            CLIENT,
            None,
            None,
        )
        .expect("files");
        let complete: BTreeSet<String> = files
            .as_array()
            .unwrap()
            .iter()
            .filter(|f| f["complete"] == true)
            .map(|f| f["path"].as_str().unwrap().to_owned())
            .collect();
        for (j, p) in &acked.files {
            if j == id {
                assert!(complete.contains(p), "job {id}: acknowledged file {p} lost");
            }
        }
    }
}

#[test]
fn acknowledged_writes_survive_sigkills_of_the_server() {
    let rounds: usize = std::env::var("COMVS_CRASH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut rng = Rng::new(7);
    let acked = Arc::new(Mutex::new(Acked::default()));
    let mut port = 0;
    let t0 = Instant::now();
    for round in 0..rounds {
        let s = server(&data, port);
        port = s.1.rsplit(':').next().unwrap().parse().unwrap();
        // Everything acknowledged before this kill must have survived the previous ones.
        check(&s.1, &acked.lock().unwrap());
        let stop = Arc::new(AtomicBool::new(false));
        let threads: Vec<_> = (0..3)
            .map(|k| {
                let (url, stop, acked) = (s.1.clone(), stop.clone(), acked.clone());
                std::thread::spawn(move || {
                    if k < 2 {
                        client_loop(&url, &stop, &acked)
                    } else {
                        worker_loop(&url, &stop, &acked)
                    }
                })
            })
            .collect();
        std::thread::sleep(Duration::from_millis(150 + (rng.f64() * 600.0) as u64));
        drop(s); // SIGKILL mid-write
        stop.store(true, Ordering::Relaxed);
        for t in threads {
            t.join().unwrap();
        }
        let a = acked.lock().unwrap();
        eprintln!(
            "round {round}: killed; acknowledged so far {} jobs, {} files, {} commits, {} leases",
            a.jobs.len(),
            a.files.len(),
            a.committed.len(),
            a.leases.len()
        );
    }
    let s = server(&data, port);
    check(&s.1, &acked.lock().unwrap());
    let a = acked.lock().unwrap();
    assert!(
        a.files.len() > 10,
        "the clients got work done between kills"
    );
    eprintln!(
        "{rounds} SIGKILLs in {:.1} s: every acknowledged job, file, commit and lease intact",
        t0.elapsed().as_secs_f64()
    );
}
