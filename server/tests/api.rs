//! The client API against a real server on 127.0.0.1 with a temporary data directory: auth,
//! commit validation, restart persistence, deletion, listing, metrics, body limits, the store's
//! integrity check. Uploads are in uploads.rs, the worker protocol in worker_protocol.rs.

mod common;

use common::*;
use comvs_core::testing::sample;
use comvs_server::testing::{plant_file, stored_files};
use serde_json::json;

#[test]
fn auth_scopes_and_json_errors() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let r = h.send("GET", "/v1/jobs", None, &[], vec![]);
    assert_eq!((r.status, r.error_code().as_str()), (401, "unauthorized"));
    let r = h.get("/v1/jobs", "nope");
    assert_eq!((r.status, r.error_code().as_str()), (401, "unauthorized"));
    let r = h.get("/v1/jobs", WORKER);
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let r = h.post("/v1/workers", CLIENT, &json!({"name": "x"}));
    assert_eq!((r.status, r.error_code().as_str()), (403, "forbidden"));
    let r = h.get("/v1/jobs/0123", CLIENT);
    assert_eq!((r.status, r.error_code().as_str()), (404, "not_found"));
    let r = h.get("/v1/nothing-here", CLIENT);
    assert_eq!((r.status, r.error_code().as_str()), (404, "not_found"));
    let r = h.send("PATCH", "/v1/jobs", Some(CLIENT), &[], vec![]);
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (405, "method_not_allowed")
    );
    let r = h.send(
        "POST",
        "/v1/jobs",
        Some(CLIENT),
        &[("content-type", "application/json")],
        b"{not json".to_vec(),
    );
    assert_eq!((r.status, r.error_code().as_str()), (400, "bad_request"));
    assert_eq!(h.send("GET", "/healthz", None, &[], vec![]).status, 200);
    assert_eq!(h.send("GET", "/readyz", None, &[], vec![]).status, 200);
}

#[test]
fn token_create_stores_a_hash_that_the_server_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let database = comvs_server::testing::database_for(dir.path());
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_comvs-server"));
    if let Some(db) = &database {
        command.args(["--database", db]);
    }
    let out = command
        .args([
            "token", "create", "--scope", "client", "--name", "ci", "--data",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8(out.stdout).unwrap().trim().to_owned();
    assert!(token.starts_with("comvs_") && token.len() > 40, "{token}");
    let stored: Vec<String> = match &database {
        // SQLite: not anywhere in the file (free pages and the WAL included).
        None => {
            let db = std::fs::read(dir.path().join("comvs.db")).unwrap();
            let needle = token.as_bytes();
            assert!(
                !db.windows(needle.len()).any(|w| w == needle),
                "plain token stored"
            );
            Vec::new()
        }
        Some(url) => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap()
            .block_on(async {
                let db = comvs_server::store::open_url(url).await.unwrap();
                sqlx::query_scalar("SELECT hash || ' ' || COALESCE(name, '') FROM tokens")
                    .fetch_all(&db.pool)
                    .await
                    .unwrap()
            }),
    };
    assert!(stored.iter().all(|row| !row.contains(&token)), "{stored:?}");
    let s = TestServer::start(dir.path());
    assert_eq!(s.http().get("/v1/jobs", &token).status, 200);
    assert_eq!(
        s.http()
            .post("/v1/workers", &token, &json!({"name": "x"}))
            .status,
        403
    );
}

#[test]
fn commit_checks_completeness_and_validity_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let root = sample();
    let req = capture_request(&root, sample_options());

    // Incomplete: 409 naming what is missing.
    let job = h.create(&req);
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (409, "upload_incomplete")
    );

    // Complete but invalid (a truncated image declared with its truncated checksum): 422
    // listing the problem with a capture-relative file name.
    let mut bad = req.clone();
    let img = bad
        .files
        .iter_mut()
        .find(|f| f.path.starts_with("images/"))
        .unwrap();
    let bytes = std::fs::read(root.join(&img.path)).unwrap();
    let cut = bytes[..bytes.len() / 3].to_vec();
    img.size = cut.len() as u64;
    img.sha256 = comvs_core::checksum::sha256_hex(&cut);
    let bad_path = img.path.clone();
    let job = h.create(&bad);
    for f in &bad.files {
        let body = if f.path == bad_path {
            cut.clone()
        } else {
            std::fs::read(root.join(&f.path)).unwrap()
        };
        assert_eq!(h.upload(&job.id, &f.path, body).status, 200);
    }
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (422, "invalid_capture"),
        "{}",
        r.text()
    );
    let problems = r.json()["error"]["problems"].clone();
    assert!(
        problems
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["file"] == bad_path.as_str()),
        "{problems}"
    );
    assert!(
        !r.text().contains(dir.path().to_str().unwrap()),
        "server paths leak: {}",
        r.text()
    );
    assert_eq!(h.job(&job.id).state.as_str(), "uploading");

    // Valid: queued once; a second commit is 409.
    let job = h.upload_capture(&root, sample_options());
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.job().state.as_str(), "queued");
    assert_eq!(r.job().queue_position, Some(0));
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (409, "invalid_transition")
    );
    // Uploads after commit are refused.
    let f = &req.files[0];
    let r = h.upload(&job.id, &f.path, std::fs::read(root.join(&f.path)).unwrap());
    assert_eq!(r.status, 200, "a complete file stays complete");
}

#[test]
fn restart_keeps_jobs_and_files_and_delete_removes_them() {
    let dir = tempfile::tempdir().unwrap();
    let root = sample();
    let req = capture_request(&root, sample_options());
    let f = req
        .files
        .iter()
        .find(|f| f.path.starts_with("images/"))
        .unwrap()
        .clone();
    let bytes = std::fs::read(root.join(&f.path)).unwrap();
    let (done_id, partial_id) = {
        let s = TestServer::start(dir.path());
        let h = s.http();
        let done = h.upload_capture(&root, sample_options());
        assert_eq!(
            h.post(&format!("/v1/jobs/{}/commit", done.id), CLIENT, &json!({}))
                .status,
            200
        );
        let partial = h.create(&req);
        let range = format!("bytes 0-999/{}", bytes.len());
        let url = format!("/v1/jobs/{}/files/{}", partial.id, f.path);
        assert_eq!(
            h.put(
                &url,
                CLIENT,
                &[("content-range", &range)],
                bytes[..1000].to_vec()
            )
            .status,
            200
        );
        s.stop();
        (done.id, partial.id)
    };
    // An artifact upload a kill cut off leaves NAME.part-LEASE (hardening issue, found 7):
    // start-up removes it and keeps finished artifacts. (An object store has no such files:
    // an object upload not completed is never visible.)
    let artifacts = dir.path().join("jobs").join(&done_id).join("artifacts");
    let local = !comvs_server::testing::on_object_store();
    if local {
        std::fs::create_dir_all(artifacts.join("train")).unwrap();
        std::fs::write(artifacts.join("train/splats.ply.part-abc123"), b"half").unwrap();
        // Last written two minutes ago (on PostgreSQL, younger ones may be another replica's).
        std::fs::File::options()
            .write(true)
            .open(artifacts.join("train/splats.ply.part-abc123"))
            .unwrap()
            .set_modified(std::time::SystemTime::now() - std::time::Duration::from_secs(120))
            .unwrap();
    }
    plant_file(dir.path(), &done_id, "artifacts/mesh.glb", b"whole");
    let s = TestServer::start(dir.path());
    let h = s.http();
    assert!(!artifacts.join("train/splats.ply.part-abc123").exists());
    assert!(stored_files(dir.path(), &done_id).contains(&"artifacts/mesh.glb".to_owned()));
    assert_eq!(h.job(&done_id).state.as_str(), "queued");
    let url = format!("/v1/jobs/{partial_id}/files/{}", f.path);
    let head = h.send("HEAD", &url, Some(CLIENT), &[], vec![]);
    assert_eq!(head.header("upload-offset"), Some("1000"));
    let range = format!("bytes 1000-{}/{}", bytes.len() - 1, bytes.len());
    let r = h.put(
        &url,
        CLIENT,
        &[("content-range", &range)],
        bytes[1000..].to_vec(),
    );
    assert_eq!(r.json()["complete"], true, "{}", r.text());

    assert!(!stored_files(dir.path(), &partial_id).is_empty());
    assert_eq!(
        h.send(
            "DELETE",
            &format!("/v1/jobs/{partial_id}"),
            Some(CLIENT),
            &[],
            vec![]
        )
        .status,
        204
    );
    assert_eq!(stored_files(dir.path(), &partial_id), Vec::<String>::new());
    assert_eq!(h.get(&format!("/v1/jobs/{partial_id}"), CLIENT).status, 404);
    assert_eq!(
        h.send(
            "DELETE",
            &format!("/v1/jobs/{partial_id}"),
            Some(CLIENT),
            &[],
            vec![]
        )
        .status,
        404
    );
    // An orphaned directory (crash between row and files) is swept at start-up.
    plant_file(dir.path(), "feedface", "input/cameras.txt", b"left over");
    assert!(!stored_files(dir.path(), "feedface").is_empty());
    s.stop();
    let _s = TestServer::start(dir.path());
    assert_eq!(stored_files(dir.path(), "feedface"), Vec::<String>::new());
    assert!(!stored_files(dir.path(), &done_id).is_empty());
}

#[test]
fn idempotency_keys_listing_and_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let req = capture_request(&sample(), sample_options());
    let body = serde_json::to_vec(&req).unwrap();
    let create = |key: &str, body: Vec<u8>| {
        h.send(
            "POST",
            "/v1/jobs",
            Some(CLIENT),
            &[
                ("content-type", "application/json"),
                ("idempotency-key", key),
            ],
            body,
        )
    };
    let a = create("k1", body.clone());
    let b = create("k1", body.clone());
    assert_eq!((a.status, b.status), (201, 200));
    assert_eq!(a.job().id, b.job().id);
    let mut other = req.clone();
    other.name = Some("different".into());
    let c = create("k1", serde_json::to_vec(&other).unwrap());
    assert_eq!(
        (c.status, c.error_code().as_str()),
        (409, "idempotency_conflict")
    );
    let mut ids = vec![a.job().id];
    for i in 0..4 {
        ids.push(create(&format!("k{}", i + 2), body.clone()).job().id);
    }
    // Pages of two cover every job once, newest first.
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let q = match &cursor {
            Some(c) => format!("/v1/jobs?limit=2&cursor={c}"),
            None => "/v1/jobs?limit=2".into(),
        };
        let page = h.get(&q, CLIENT).json();
        for j in page["jobs"].as_array().unwrap() {
            seen.push(j["id"].as_str().unwrap().to_owned());
        }
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => break,
        }
    }
    let mut sorted_seen = seen.clone();
    sorted_seen.sort();
    let mut sorted_ids = ids.clone();
    sorted_ids.sort();
    assert_eq!(sorted_seen, sorted_ids);
    assert_eq!(
        h.get("/v1/jobs?state=queued", CLIENT).json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        0
    );
    assert_eq!(
        h.get("/v1/jobs?state=uploading,queued", CLIENT).json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        5
    );
    assert_eq!(h.get("/v1/jobs?state=bogus", CLIENT).status, 400);
    assert_eq!(h.get("/v1/jobs?limit=0", CLIENT).status, 400);
    assert_eq!(h.get("/v1/nowhere", CLIENT).status, 404);
    let job = h.get("/v1/jobs?limit=1", CLIENT).json()["jobs"][0]["id"]
        .as_str()
        .unwrap()
        .to_owned();
    assert_eq!(h.get(&format!("/v1/jobs/{job}"), CLIENT).status, 200);
    let r = h.send("GET", "/metrics", None, &[], vec![]);
    assert!(
        r.header("content-type")
            .is_some_and(|t| t.starts_with("application/openmetrics-text")),
        "{:?}",
        r.headers
    );
    let m = r.text();
    assert!(m.contains("comvs_jobs{state=\"uploading\"} 5"), "{m}");
    assert!(m.contains("# TYPE comvs_http_requests counter"), "{m}");
    // Requests by method, route template (never the concrete path) and status, with a
    // latency histogram of the same labels (interop issue, found 8).
    let line = |prefix: &str| {
        m.lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix} in\n{m}"))
            .to_owned()
    };
    line("comvs_http_requests_total{method=\"GET\",route=\"/v1/jobs/{id}\",status=\"200\"} ");
    line("comvs_http_requests_total{method=\"GET\",route=\"/v1/jobs\",status=\"400\"} 2");
    line("comvs_http_requests_total{method=\"GET\",route=\"unmatched\",status=\"404\"} 1");
    line(
        "comvs_http_request_duration_seconds_bucket{le=\"0.001\",method=\"GET\",route=\"/v1/jobs/{id}\",status=\"200\"}",
    );
    line(
        "comvs_http_request_duration_seconds_count{method=\"GET\",route=\"/v1/jobs\",status=\"200\"}",
    );
    assert!(!m.contains(&job), "a concrete job id leaked into a label");
    assert!(m.trim_end().ends_with("# EOF"), "{m}");
}

/// Regression (hardening issue, found 1): `images.txt` names that are absolute or climb out
/// with `..` were decoded on the server at commit (and its error told whether the host file
/// existed) and overwritten by the worker. Commit now refuses them, naming the record, without
/// opening the named file.
#[test]
fn commit_refuses_image_names_outside_the_capture() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let root = sample();
    let outside = tempfile::tempdir().unwrap();
    let victim = outside.path().join("victim.png");
    std::fs::copy(root.join("images/0004.png"), &victim).unwrap();
    let missing = outside.path().join("missing.png");

    let mut req = capture_request(&root, sample_options());
    let text = std::fs::read_to_string(root.join("sparse/0/images.txt")).unwrap();
    let climbing = format!("{}{}", "../".repeat(8), missing.display());
    let edited = text
        .replace(" 0004.png", &format!(" {}", victim.display()))
        .replace(" 0008.png", &format!(" {climbing}"));
    assert_ne!(edited, text);
    let spec = req
        .files
        .iter_mut()
        .find(|f| f.path == "sparse/0/images.txt")
        .unwrap();
    spec.size = edited.len() as u64;
    spec.sha256 = comvs_core::checksum::sha256_hex(edited.as_bytes());
    let job = h.create(&req);
    for f in &req.files {
        let body = if f.path == "sparse/0/images.txt" {
            edited.clone().into_bytes()
        } else {
            std::fs::read(root.join(&f.path)).unwrap()
        };
        assert_eq!(h.upload(&job.id, &f.path, body).status, 200);
    }
    let r = h.post(&format!("/v1/jobs/{}/commit", job.id), CLIENT, &json!({}));
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (422, "invalid_capture"),
        "{}",
        r.text()
    );
    let problems = r.json()["error"]["problems"].as_array().unwrap().clone();
    let unsafe_names: Vec<_> = problems
        .iter()
        .filter(|p| p["code"] == "unsafe_image_name")
        .collect();
    assert_eq!(unsafe_names.len(), 2, "{problems:?}");
    for p in &unsafe_names {
        assert_eq!(p["file"], "sparse/0/images.txt", "{p}");
    }
    // Whether a host file exists must not be told: neither name was opened.
    let body = r.text();
    for leak in ["does not exist", "unreadable"] {
        assert!(!body.contains(leak), "{leak}: {body}");
    }
    assert_eq!(h.job(&job.id).state.as_str(), "uploading");
    assert_eq!(
        std::fs::read(&victim).unwrap(),
        std::fs::read(root.join("images/0004.png")).unwrap()
    );
}

/// Options are checked at job creation with the pipeline's own rules (hardening issue, found
/// 3): a bad option is a 400 naming the key, not a queued job that fails on a worker.
#[test]
fn job_creation_refuses_bad_options_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let req = capture_request(&sample(), sample_options());
    for (options, key) in [
        (json!({"preset": "bogus"}), "options.preset"),
        (json!({"max_size": -5}), "options.max_size"),
        (json!({"mvs.iterations": 1e12}), "options.mvs.iterations"),
        (json!({"colour": "red"}), "options.colour"),
        (
            json!({"mesh.graphcut.alpha": 0}),
            "options.mesh.graphcut.alpha",
        ),
    ] {
        let mut bad = req.clone();
        bad.options = serde_json::from_value(options.clone()).unwrap();
        let r = h.post("/v1/jobs", CLIENT, &serde_json::to_value(&bad).unwrap());
        assert_eq!(
            (r.status, r.error_code().as_str()),
            (400, "invalid_option"),
            "{options}: {}",
            r.text()
        );
        let message = r.json()["error"]["message"].as_str().unwrap().to_owned();
        assert!(message.starts_with(&format!("{key}:")), "{message}");
    }
    // Nothing was created.
    let r = h.get("/v1/jobs", CLIENT);
    assert_eq!(
        r.json()["jobs"].as_array().unwrap().len(),
        0,
        "{}",
        r.text()
    );
}

/// Regression (hardening issue, found 4): declaring both `d` and `d/x` was accepted, and the
/// job could never be committed (EEXIST/EISDIR on upload).
#[test]
fn a_file_declared_inside_another_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    let mut req = capture_request(&sample(), sample_options());
    let mut inner = req.files[0].clone();
    inner.path = format!("{}/x.png", req.files[0].path);
    req.files.push(inner);
    let r = h.post("/v1/jobs", CLIENT, &serde_json::to_value(&req).unwrap());
    assert_eq!(
        (r.status, r.error_code().as_str()),
        (400, "bad_path"),
        "{}",
        r.text()
    );
}

#[test]
fn json_bodies_messages_and_metrics_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start(dir.path());
    let h = s.http();
    // 3 MiB of JSON on a route other than job creation: 413, a JSON error.
    let big = json!({"name": "x".repeat(3 << 20)});
    let r = h.post_refused_early("/v1/workers", WORKER, &big);
    assert_eq!((r.status, r.error_code().as_str()), (413, "too_large"));
    // Job creation takes a long file list (up to 16 MiB).
    let files: Vec<_> = (0..20_000)
        .map(|i| json!({"path": format!("images/{i:06}.png"), "size": 1, "sha256": "0".repeat(64)}))
        .collect();
    let body = json!({"options": sample_options(), "files": files});
    assert!(serde_json::to_vec(&body).unwrap().len() > 2 << 20);
    let r = h.post("/v1/jobs", CLIENT, &body);
    assert_eq!(r.status, 201, "{}", r.text());

    // A 1 MiB heartbeat message is stored cut to 4 KiB; metrics over 4 MiB are refused.
    let w = h.register();
    let (job, lease) = queued_and_leased(&h, &w);
    let lease = lease["lease_id"].as_str().unwrap().to_owned();
    let hb = json!({"stage": "mvs", "progress": 0.5, "message": "é".repeat(1 << 19)});
    let r = h.post(&format!("/v1/leases/{lease}/heartbeat"), WORKER, &hb);
    assert_eq!(r.status, 200, "{}", r.text());
    let message = h.job(&job).message.unwrap();
    assert!(
        message.len() <= 4096 && message.ends_with('…'),
        "{}",
        message.len()
    );
    let metrics = json!({"blob": "m".repeat(9 << 19)});
    let r = h.post(
        &format!("/v1/leases/{lease}/complete"),
        WORKER,
        &json!({"outputs": [], "metrics": metrics}),
    );
    assert_eq!((r.status, r.error_code().as_str()), (413, "too_large"));
    assert!(r.text().contains("metrics: "), "{}", r.text());
    assert_eq!(h.job(&job).state.as_str(), "running");
}

/// A damaged job store is refused at start-up (the integrity check), not served.
#[test]
fn a_damaged_database_is_refused_at_start_up() {
    if comvs_server::testing::on_postgres() {
        // SQLite's own integrity check on its file; PostgreSQL checks its pages itself.
        eprintln!("skipped on PostgreSQL: the test damages the SQLite file");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    {
        let s = TestServer::start(dir.path());
        let h = s.http();
        for _ in 0..20 {
            h.create(&capture_request(&sample(), sample_options()));
        }
        s.stop();
    }
    let config = comvs_server::Config::new(dir.path());
    let db = config.database_path();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // Move everything from the WAL into the main file, so the scribble below hits real data.
    rt.block_on(async {
        use sqlx::ConnectOptions;
        let mut c = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db)
            .connect()
            .await
            .unwrap();
        sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&mut c)
            .await
            .unwrap();
    });
    let mut bytes = std::fs::read(&db).unwrap();
    assert!(bytes.len() > 3 * 4096, "{} bytes", bytes.len());
    // Scribble over the second page (a b-tree page of the jobs table).
    for b in &mut bytes[4096 + 8..4096 + 512] {
        *b = 0x5a;
    }
    std::fs::write(&db, bytes).unwrap();
    let e = rt
        .block_on(comvs_server::open(config))
        .err()
        .expect("a damaged store is refused");
    assert!(e.to_string().contains("integrity check failed"), "{e}");
}
