//! The worker protocol against a real server on 127.0.0.1: leases, heartbeats, downloads of
//! inputs, artifacts and completion, fencing and expiry with backoff, failures and retries
//! with checkpoints, partial checkpoints, leases bound to their worker's token.

mod common;

use std::time::Duration;

use common::*;
use comvs_core::testing::sample;
use serde_json::json;

#[test]
fn worker_protocol_from_lease_to_download() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let w = h.register();
    // Nothing queued: long poll answers 204 after the wait.
    let t = std::time::Instant::now();
    assert!(h.lease(&w, 0.3).is_none());
    assert!(t.elapsed() >= Duration::from_millis(250));
    // A lease request waiting when the job is committed gets it at once.
    let job = h.upload_capture(&sample(), sample_options());
    let waiter = {
        let url = s.url.clone();
        let w = w.clone();
        std::thread::spawn(move || Http::new(&url).lease(&w, 20.0))
    };
    std::thread::sleep(Duration::from_millis(300));
    let t = std::time::Instant::now();
    assert_eq!(
        h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}))
            .status,
        200
    );
    let lease = waiter.join().unwrap().expect("woken with a lease");
    assert!(t.elapsed() < Duration::from_secs(2));
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    assert_eq!(lease["attempt"], 1);
    assert_eq!(lease["options"]["preset"], "fast");
    let files = lease["files"].as_array().unwrap();
    assert!(!files.is_empty());

    // Inputs come back byte for byte.
    let p = files[0]["path"].as_str().unwrap();
    let r = h.get(&format!("/v1/leases/{l}/files/{p}"), WORKER);
    assert_eq!(r.body, std::fs::read(sample().join(p)).unwrap());

    // Heartbeat progress shows in the job.
    let r = h.post(
        &format!("/v1/leases/{l}/heartbeat"),
        WORKER,
        &json!({"stage": "mvs", "progress": 0.25, "message": "patchmatch 3/13"}),
    );
    assert_eq!((r.status, r.json()["cancel"].clone()), (200, json!(false)));
    let j = h.job(&job.id);
    assert_eq!(
        (j.state.as_str(), j.stage.as_deref(), j.progress),
        ("running", Some("mvs"), 0.25)
    );
    assert_eq!(j.message.as_deref(), Some("patchmatch 3/13"));

    // Artifacts: checksum checked; checkpoint; outputs; complete.
    let r = h.put(
        &format!("/v1/leases/{l}/artifacts/mesh.glb"),
        WORKER,
        &[(
            "x-content-sha256",
            &comvs_core::checksum::sha256_hex(b"other"),
        )],
        b"glb bytes".to_vec(),
    );
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (422, "checksum_mismatch")
    );
    let glb: Vec<u8> = (0..100_000u32).map(|i| (i * 7 % 251) as u8).collect();
    assert_eq!(h.upload_artifact(&l, "mesh.glb", &glb).status, 201);
    assert_eq!(h.upload_artifact(&l, "mvs/fused.ply", b"ply").status, 201);
    let r = h.post(
        &format!("/v1/leases/{l}/checkpoint"),
        WORKER,
        &json!({"stage": "mvs", "files": ["mvs/fused.ply"]}),
    );
    assert_eq!(r.status, 204, "{}", r.text());
    assert_eq!(h.job(&job.id).checkpoint.as_deref(), Some("mvs"));
    let r = h.post(
        &format!("/v1/leases/{l}/complete"),
        WORKER,
        &json!({"outputs": ["missing.glb"]}),
    );
    assert_eq!(r.status, 400);
    let events = {
        let url = s.url.clone();
        let id = job.id.clone();
        std::thread::spawn(move || Http::new(&url).get(&format!("/v1/jobs/{id}/events"), CLIENT))
    };
    std::thread::sleep(Duration::from_millis(200));
    let r = h.post(
        &format!("/v1/leases/{l}/complete"),
        WORKER,
        &json!({"outputs": ["mesh.glb"], "metrics": {"faces": 12}}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let j = r.job();
    assert_eq!((j.state.as_str(), j.progress), ("succeeded", 1.0));
    assert_eq!(j.metrics, Some(json!({"faces": 12})));
    assert_eq!(j.outputs.len(), 1);
    assert_eq!(j.outputs[0].sha256, comvs_core::checksum::sha256_hex(&glb));

    // The event stream ended with the final state.
    let ev = events.join().unwrap();
    assert_eq!(ev.header("content-type"), Some("text/event-stream"));
    let text = ev.text();
    assert!(text.contains("event: job"), "{text}");
    let last = text.lines().rfind(|l| l.starts_with("data:")).unwrap();
    let last: serde_json::Value = serde_json::from_str(&last[5..]).unwrap();
    assert_eq!(last["state"], "succeeded");

    // Download, whole and by range.
    let url = &j.outputs[0].url;
    assert_eq!(h.get(url, CLIENT).body, glb);
    let r = h.send(
        "GET",
        url,
        Some(CLIENT),
        &[("range", "bytes=1000-1999")],
        vec![],
    );
    assert_eq!(r.status, 206);
    assert_eq!(r.body, glb[1000..2000].to_vec());
    assert_eq!(r.header("content-range"), Some("bytes 1000-1999/100000"));
    // RFC 9110 (hardening issue, found 10): a suffix longer than the file is the whole file;
    // a multi-range request may be (and is) answered with the whole file; an unsatisfiable
    // range is a JSON 416 with the size.
    let get_range = |range: &str| h.send("GET", url, Some(CLIENT), &[("range", range)], vec![]);
    let r = get_range("bytes=-500");
    assert_eq!((r.status, r.body.len()), (206, 500));
    let r = get_range("bytes=-200000");
    assert_eq!((r.status, &r.body), (200, &glb));
    let r = get_range("bytes=0-9,20-29");
    assert_eq!((r.status, &r.body), (200, &glb));
    let r = get_range("bytes=200000-");
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (416, "range_not_satisfiable")
    );
    assert_eq!(r.header("content-range"), Some("bytes */100000"));

    // The lease is done: heartbeats are fenced; cancel after success is 409.
    let r = h.post(
        &format!("/v1/leases/{l}/heartbeat"),
        WORKER,
        &json!({"stage": "mesh", "progress": 1.0}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (409, "lease_lost"));
    let r = h.post(&format!("/v1/jobs/{}/cancel", job.id), CLIENT, &json!({}));
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (409, "invalid_transition")
    );
    let log = h.get(&format!("/v1/jobs/{}/log", job.id), CLIENT).text();
    assert!(
        log.contains("queued -> running") && log.contains("running -> succeeded"),
        "{log}"
    );
}

#[test]
fn expired_leases_requeue_with_backoff_and_fence_the_old_worker() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start_with(dir.path(), |c| {
        c.lease_ttl = Duration::from_millis(800);
        c.max_attempts = 2;
    });
    let h = s.http();
    let (w1, w2) = (h.register(), h.register());
    let (id, lease) = queued_and_leased(&h, &w1);
    let l1 = lease["lease_id"].as_str().unwrap().to_owned();
    // No heartbeats: the job returns to the queue.
    wait_until(10.0, "re-queue", || h.job(&id).state.as_str() == "queued");
    let j = h.job(&id);
    assert_eq!(
        j.error.as_ref().map(|e| e.code.as_str()),
        Some("lease_expired")
    );
    assert_eq!(j.attempt, 1);
    // A second worker takes it; the first one is fenced everywhere.
    let lease2 = h.lease(&w2, 5.0).expect("re-leased");
    assert_eq!(
        (lease2["job_id"].as_str(), lease2["attempt"].as_u64()),
        (Some(id.as_str()), Some(2))
    );
    let r = h.post(
        &format!("/v1/leases/{l1}/heartbeat"),
        WORKER,
        &json!({"stage": "mvs", "progress": 0.5}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (409, "lease_lost"));
    assert_eq!(h.upload_artifact(&l1, "mesh.glb", b"stale").status, 409);
    let r = h.post(
        &format!("/v1/leases/{l1}/complete"),
        WORKER,
        &json!({"outputs": []}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (409, "lease_lost"));
    // The last attempt expiring too fails the job for good.
    wait_until(10.0, "final failure", || {
        h.job(&id).state.as_str() == "failed"
    });
    assert!(h.lease(&w1, 0.0).is_none());
    // A client retry starts a new round.
    let r = h.post(&format!("/v1/jobs/{id}/retry"), CLIENT, &json!({}));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!((r.job().state.as_str(), r.job().attempt), ("queued", 0));
}

#[test]
fn failures_retry_with_checkpoint_and_cancel_reaches_the_worker() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let w = h.register();
    let (id, lease) = queued_and_leased(&h, &w);
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    assert_eq!(
        h.upload_artifact(&l, "mvs/fused.ply", b"points").status,
        201
    );
    let cp = json!({"stage": "mvs", "files": ["mvs/fused.ply"]});
    assert_eq!(
        h.post(&format!("/v1/leases/{l}/checkpoint"), WORKER, &cp)
            .status,
        204
    );
    // A retryable failure: back to the queue, and the next lease carries the checkpoint.
    let r = h.post(
        &format!("/v1/leases/{l}/fail"),
        WORKER,
        &json!({"code": "gpu_lost", "message": "device lost", "retryable": true}),
    );
    assert_eq!((r.status, r.job().state.as_str()), (200, "queued"));
    let lease = h.lease(&w, 5.0).expect("retried");
    assert_eq!(lease["checkpoint"]["stage"], "mvs");
    assert_eq!(lease["checkpoint"]["files"][0]["path"], "mvs/fused.ply");
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    let r = h.get(&format!("/v1/leases/{l}/artifacts/mvs/fused.ply"), WORKER);
    assert_eq!(r.body, b"points");
    // Cancel while running: the heartbeat reply says so; completing is refused.
    let r = h.post(&format!("/v1/jobs/{id}/cancel"), CLIENT, &json!({}));
    assert_eq!((r.status, r.job().state.as_str()), (200, "canceled"));
    let r = h.post(
        &format!("/v1/leases/{l}/heartbeat"),
        WORKER,
        &json!({"stage": "mvs", "progress": 0.5}),
    );
    assert_eq!((r.status, r.json()["cancel"].clone()), (200, json!(true)));
    assert_eq!(
        h.post(
            &format!("/v1/leases/{l}/complete"),
            WORKER,
            &json!({"outputs": []})
        )
        .status,
        409
    );
    // A non-retryable failure fails at once.
    let (id, lease) = queued_and_leased(&h, &w);
    let l = lease["lease_id"].as_str().unwrap();
    let r = h.post(
        &format!("/v1/leases/{l}/fail"),
        WORKER,
        &json!({"code": "invalid_input", "message": "no points", "retryable": false}),
    );
    let j = r.job();
    assert_eq!(
        (j.state.as_str(), j.error.unwrap().code.as_str()),
        ("failed", "invalid_input")
    );
    assert_eq!(h.job(&id).state.as_str(), "failed");
}

/// A checkpoint inside a stage (`partial`) keeps its files for the next attempt but does not
/// mark the stage finished; before any stage finished, the lease still carries the files.
#[test]
fn partial_checkpoints_keep_files_without_finishing_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let w = h.register();
    let (id, lease) = queued_and_leased(&h, &w);
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    assert_eq!(
        h.upload_artifact(&l, "train/state.bin", b"state").status,
        201
    );
    let cp = json!({"stage": "mvs", "files": ["train/state.bin"], "partial": true});
    assert_eq!(
        h.post(&format!("/v1/leases/{l}/checkpoint"), WORKER, &cp)
            .status,
        204
    );
    assert_eq!(h.job(&id).checkpoint, None);
    let r = h.post(
        &format!("/v1/leases/{l}/fail"),
        WORKER,
        &json!({"code": "gpu_lost", "message": "device lost", "retryable": true}),
    );
    assert_eq!(r.status, 200);
    let lease = h.lease(&w, 5.0).expect("retried");
    assert_eq!(lease["checkpoint"]["stage"], "", "{lease}");
    assert_eq!(lease["checkpoint"]["files"][0]["path"], "train/state.bin");
}

#[test]
fn a_lease_answers_only_the_token_that_registered_its_worker() {
    const OTHER: &str = "second-worker-token";
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start_with(dir.path(), |c| c.worker_tokens.push(OTHER.into()));
    let h = s.http();
    let w = h.register();
    let (job, lease) = queued_and_leased(&h, &w);
    let lease = lease["lease_id"].as_str().unwrap().to_owned();

    // Another worker token that learned the worker id or the lease id gets 403 everywhere.
    let r = h.post(
        &format!("/v1/workers/{w}/lease?wait_s=0"),
        OTHER,
        &json!({}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let hb = json!({"stage": "mvs", "progress": 0.5});
    let r = h.post(&format!("/v1/leases/{lease}/heartbeat"), OTHER, &hb);
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let r = h.post(
        &format!("/v1/leases/{lease}/fail"),
        OTHER,
        &json!({"code": "x", "message": "hijacked", "retryable": false}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let r = h.post(
        &format!("/v1/leases/{lease}/complete"),
        OTHER,
        &json!({"outputs": [], "metrics": {}}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let r = h.get(&format!("/v1/leases/{lease}/files/images.txt"), OTHER);
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    assert_eq!(h.job(&job).state.as_str(), "running", "nothing changed");

    // The job's own worker goes on.
    let r = h.post(&format!("/v1/leases/{lease}/heartbeat"), WORKER, &hb);
    assert_eq!(r.status, 200, "{}", r.text());
    // A worker registered with the other token gets its own leases, not this one.
    let r = h.post("/v1/workers", OTHER, &json!({"name": "other"}));
    assert_eq!(r.status, 201, "{}", r.text());
    let r = h.post(
        &format!("/v1/leases/{lease}/heartbeat"),
        OTHER,
        &json!({"stage": "mvs", "progress": 0.6}),
    );
    assert_eq!(r.status, 403);
}

/// A server down for longer than the lease TTL does not expire its leases at start-up: the
/// workers could not heartbeat meanwhile, and their next heartbeat is accepted.
#[test]
fn leases_survive_a_server_outage_longer_than_their_ttl() {
    let dir = tempfile::tempdir().unwrap();
    let ttl = |c: &mut comvs_server::Config| c.lease_ttl = Duration::from_millis(800);
    let server = TestServer::start_with(dir.path(), ttl);
    let h = server.http();
    let worker = h.register();
    let (id, lease) = queued_and_leased(&h, &worker);
    let l = lease["lease_id"].as_str().unwrap().to_owned();
    server.stop();
    std::thread::sleep(Duration::from_millis(1500));
    let server = TestServer::start_with(dir.path(), ttl);
    let h = server.http();
    let r = h.post(
        &format!("/v1/leases/{l}/heartbeat"),
        WORKER,
        &json!({"stage": "mvs", "progress": 0.5}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(h.job(&id).state.to_string(), "running");
    // Without heartbeats it still expires one TTL later.
    wait_until(10.0, "the lease to expire", || {
        h.job(&id).state.to_string() == "queued"
    });
    server.stop();
}
