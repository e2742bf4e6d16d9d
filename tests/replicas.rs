//! Several server replicas on one PostgreSQL store (scale-out issue): two `comvs-server`
//! processes on one database and one file store (a shared data directory, or with
//! `COMVS_TEST_S3` one object-store prefix and a data directory each), a worker on each. An upload started on one replica is finished on the other; a dashboard
//! stream on one replica sees a job the other replica leased; the replica whose worker holds
//! the job is SIGKILLed mid-job, and the job still finishes, once, through the other.
//!
//! Runs where `COMVS_TEST_POSTGRES` names a PostgreSQL server (`.ci/run` starts one with
//! `scripts/test-postgres.sh`); without it there is nothing to share and it says so.

use std::io::BufRead;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

mod common;
use common::{Proc, call};

const CLIENT: &str = "replica-client";
const WORKER: &str = "replica-worker";

fn worker(url: &str, dir: &std::path::Path, name: &str) -> Proc {
    let log = std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_e2e-worker"))
        .args(["--server", url, "--token", WORKER, "--wait-s", "1"])
        .args(["--name", name])
        .arg("--work-dir")
        .arg(dir.join(format!("work-{name}")))
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    Proc(child)
}

fn job(url: &str, id: &str) -> Value {
    let (status, j) = call("GET", &format!("{url}/v1/jobs/{id}"), CLIENT, None, None).unwrap();
    assert_eq!(status, 200, "{j}");
    j
}

fn put_range(url: &str, id: &str, path: &str, bytes: &[u8], range: std::ops::Range<usize>) {
    let header = format!("bytes {}-{}/{}", range.start, range.end - 1, bytes.len());
    let r = common::agent()
        .put(format!("{url}/v1/jobs/{id}/files/{path}"))
        .header("Authorization", format!("Bearer {CLIENT}"))
        .header("Content-Range", &header)
        .send(&bytes[range])
        .unwrap();
    assert_eq!(r.status(), 200, "{path} {header}");
}

/// The `job` events of `GET /v1/events` on `url`, as they come.
fn dashboard_events(url: &str) -> mpsc::Receiver<Value> {
    let (tx, rx) = mpsc::channel();
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let mut resp = agent
        .get(format!("{url}/v1/events"))
        .header("Authorization", format!("Bearer {CLIENT}"))
        .call()
        .unwrap();
    assert_eq!(resp.status(), 200);
    std::thread::spawn(move || {
        let reader = std::io::BufReader::new(resp.body_mut().as_reader());
        let mut event = String::new();
        for line in reader.lines().map_while(Result::ok) {
            if let Some(e) = line.strip_prefix("event: ") {
                event = e.to_owned();
            } else if let Some(data) = line.strip_prefix("data: ")
                && event == "job"
                && let Ok(v) = serde_json::from_str(data)
                && tx.send(v).is_err()
            {
                return;
            }
        }
    });
    rx
}

/// True (and says why) when no PostgreSQL server is named: the replicas have nothing to share.
fn skipped_without_postgres() -> bool {
    let skip = !comvs_server::testing::on_postgres();
    if skip {
        eprintln!(
            "skipped: set {} to a PostgreSQL server (scripts/test-postgres.sh)",
            comvs_server::testing::ENV
        );
    }
    skip
}

#[test]
fn two_replicas_share_uploads_events_and_a_job_whose_replica_is_killed() {
    if skipped_without_postgres() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let flags = ["--lease-ttl-s", "3", "--retry-backoff-s", "0.2"];
    // One database (common::server derives it from the data directory): one deployment. The
    // files live in a shared data directory or, with an object store, in the one bucket
    // prefix; then B has a data directory of its own, as replicas on separate machines do.
    let (replica_a, url_a) = common::server(&data, "127.0.0.1:0", (CLIENT, WORKER), &flags);
    let data_b = if comvs_server::testing::on_object_store() {
        tmp.path().join("data-b")
    } else {
        data.clone()
    };
    let (mut replica_b, url_b) =
        common::server_sharing(&data_b, &data, "127.0.0.1:0", (CLIENT, WORKER), &flags);
    let events_a = dashboard_events(&url_a);

    // Created on B, the first file half uploaded to B and the rest to A, committed on A.
    let files = common::sample_files();
    let req = common::create_request(&json!({"method": "mvs-only", "max_size": 64}), &files);
    let (status, created) = call(
        "POST",
        &format!("{url_b}/v1/jobs"),
        CLIENT,
        Some(&req),
        None,
    )
    .unwrap();
    assert_eq!(status, 201, "{created}");
    let id = created["id"].as_str().unwrap().to_owned();
    for (i, (path, bytes)) in files.iter().enumerate() {
        if i == 0 {
            let half = bytes.len() / 2;
            put_range(&url_b, &id, path, bytes, 0..half);
            let head = common::agent()
                .head(format!("{url_a}/v1/jobs/{id}/files/{path}"))
                .header("Authorization", format!("Bearer {CLIENT}"))
                .call()
                .unwrap();
            let offset = head
                .headers()
                .get("upload-offset")
                .unwrap()
                .to_str()
                .unwrap();
            assert_eq!(offset, half.to_string(), "A sees what B received");
            put_range(&url_a, &id, path, bytes, half..bytes.len());
        } else {
            put_range(&url_a, &id, path, bytes, 0..bytes.len());
        }
    }
    let (status, body) = call(
        "POST",
        &format!("{url_a}/v1/jobs/{id}/commit"),
        CLIENT,
        Some(&json!({})),
        None,
    )
    .unwrap();
    assert_eq!(status, 200, "{body}");

    // Only B has a worker: the job is leased through B, and A's dashboard stream hears of it
    // (the change was made on B).
    let dir = tmp.path();
    let worker_b = worker(&url_b, dir, "worker-b");
    let deadline = Instant::now() + Duration::from_secs(120);
    let seen_running = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "A's event stream never showed the job running"
        );
        match events_a.recv_timeout(left) {
            Ok(ev) if ev["id"] == id.as_str() && ev["state"] == "running" => break ev,
            Ok(_) => {}
            Err(e) => panic!("A's event stream: {e}"),
        }
    };
    assert_eq!(seen_running["attempt"], 1, "{seen_running}");

    // B dies mid-job; its worker can no longer heartbeat, the lease expires and A's worker
    // runs the job again.
    replica_b.0.kill().unwrap();
    replica_b.0.wait().unwrap();
    let worker_a = worker(&url_a, dir, "worker-a");
    let t = Instant::now();
    let done = loop {
        let j = job(&url_a, &id);
        if matches!(
            j["state"].as_str(),
            Some("succeeded" | "failed" | "canceled")
        ) {
            break j;
        }
        assert!(
            t.elapsed() < Duration::from_secs(600),
            "job did not finish: {j}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["attempt"], 2, "re-run once after B was killed: {done}");
    let log = common::agent()
        .get(format!("{url_a}/v1/jobs/{id}/log"))
        .header("Authorization", format!("Bearer {CLIENT}"))
        .call()
        .unwrap()
        .body_mut()
        .read_to_string()
        .unwrap();
    assert_eq!(log.matches("-> succeeded").count(), 1, "{log}");
    assert_eq!(log.matches("queued -> running").count(), 2, "{log}");
    for o in ["mesh.glb", "mesh.ply", "metrics.json"] {
        assert!(
            done["outputs"]
                .as_array()
                .unwrap()
                .iter()
                .any(|x| x["path"] == o),
            "no {o}: {done}"
        );
    }
    if comvs_server::testing::on_object_store() {
        // Nothing of the job in either replica's data directory: the bucket holds it all, the
        // capture joined from its parts (none left over) and the results.
        for d in [&data, &data_b] {
            let local = std::fs::read_dir(d.join("jobs")).map_or(0, |r| r.count());
            assert_eq!(local, 0, "{} holds job files", d.display());
        }
        let stored = comvs_server::testing::stored_files(&data, &id);
        assert!(
            stored.iter().any(|k| k == "artifacts/mesh.glb")
                && stored.iter().filter(|k| k.starts_with("input/")).count() == files.len()
                && !stored.iter().any(|k| k.starts_with("uploads/")),
            "{stored:?}"
        );
    }
    drop((worker_a, worker_b, replica_a));
}

/// The lease race: queued jobs without files drained by 8 workers (threads speaking the
/// worker protocol and doing no work), four on each replica. Every job must be leased exactly
/// once and completed once (no lease held by two workers at once: each job has one lease);
/// prints leases per second. `COMVS_RACE_JOBS` sets the number (200 in the tests).
#[test]
fn eight_workers_on_two_replicas_lease_every_job_exactly_once() {
    if skipped_without_postgres() {
        return;
    }
    let jobs: usize = std::env::var("COMVS_RACE_JOBS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let (replica_a, url_a) = common::server(&data, "127.0.0.1:0", (CLIENT, WORKER), &[]);
    let (replica_b, url_b) = common::server(&data, "127.0.0.1:0", (CLIENT, WORKER), &[]);
    let database = comvs_server::testing::database_for(&data).unwrap();
    let ids = comvs_server::testing::queue_empty_jobs(&database, jobs);

    let t0 = Instant::now();
    let leases: Vec<Vec<(String, String)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..8)
            .map(|w| {
                let url = if w % 2 == 0 { &url_a } else { &url_b };
                s.spawn(move || {
                    let (status, reg) = call(
                        "POST",
                        &format!("{url}/v1/workers"),
                        WORKER,
                        Some(&json!({"name": format!("racer-{w}")})),
                        None,
                    )
                    .unwrap();
                    assert_eq!(status, 201, "{reg}");
                    let me = reg["id"].as_str().unwrap().to_owned();
                    let mut taken = Vec::new();
                    loop {
                        let (status, lease) = call(
                            "POST",
                            &format!("{url}/v1/workers/{me}/lease?wait_s=0"),
                            WORKER,
                            Some(&json!({})),
                            None,
                        )
                        .unwrap();
                        if status == 204 {
                            return taken; // every job was queued up front: drained
                        }
                        assert_eq!(status, 200, "{lease}");
                        let lease_id = lease["lease_id"].as_str().unwrap().to_owned();
                        let (status, done) = call(
                            "POST",
                            &format!("{url}/v1/leases/{lease_id}/complete"),
                            WORKER,
                            Some(&json!({"outputs": []})),
                            None,
                        )
                        .unwrap();
                        assert_eq!(status, 200, "{done}");
                        taken.push((lease["job_id"].as_str().unwrap().to_owned(), lease_id));
                    }
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let elapsed = t0.elapsed();

    let mut per_job: std::collections::BTreeMap<&str, usize> = Default::default();
    for (job, _) in leases.iter().flatten() {
        *per_job.entry(job).or_default() += 1;
    }
    let twice: Vec<_> = per_job.iter().filter(|(_, n)| **n > 1).collect();
    assert!(twice.is_empty(), "leased more than once: {twice:?}");
    assert_eq!(per_job.len(), jobs, "every job leased");
    for id in &ids {
        assert!(per_job.contains_key(id.as_str()), "{id} never leased");
    }
    for id in ids.iter().step_by((jobs / 20).max(1)) {
        let j = job(&url_a, id);
        assert_eq!(
            (j["state"].as_str(), j["attempt"].as_u64()),
            (Some("succeeded"), Some(1))
        );
    }
    let on_a: usize = leases.iter().step_by(2).map(Vec::len).sum();
    println!(
        "lease race: {jobs} jobs drained by 8 workers on 2 replicas in {:.2} s: {:.0} leases/s \
         (lease + complete), {on_a} through replica A and {} through B; 0 leased twice",
        elapsed.as_secs_f64(),
        jobs as f64 / elapsed.as_secs_f64(),
        jobs - on_a,
    );
    drop((replica_a, replica_b));
}

/// `--max-disk-gb` across replicas: creations racing on two replicas for room that one job
/// fills; exactly one is admitted (the replicas share the quota's lock in PostgreSQL).
#[test]
fn two_replicas_admit_no_more_than_the_quota() {
    if skipped_without_postgres() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // 1 MB of room; each job declares 0.6 MB.
    let flags = ["--max-disk-gb", "0.001"];
    let (replica_a, url_a) = common::server(&data, "127.0.0.1:0", (CLIENT, WORKER), &flags);
    let (replica_b, url_b) = common::server(&data, "127.0.0.1:0", (CLIENT, WORKER), &flags);
    let barrier = std::sync::Barrier::new(8);
    let statuses: Vec<u16> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..8)
            .map(|i| {
                let url = if i % 2 == 0 { &url_a } else { &url_b };
                let barrier = &barrier;
                s.spawn(move || {
                    let body = json!({"name": format!("quota-{i}"), "files": [{
                        "path": "big.bin", "size": 600_000, "sha256": "0".repeat(64)
                    }]});
                    barrier.wait();
                    call("POST", &format!("{url}/v1/jobs"), CLIENT, Some(&body), None)
                        .unwrap()
                        .0
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let admitted = statuses.iter().filter(|s| **s == 201).count();
    let refused = statuses.iter().filter(|s| **s == 507).count();
    assert_eq!((admitted, refused), (1, 7), "{statuses:?}");
    drop((replica_a, replica_b));
}
