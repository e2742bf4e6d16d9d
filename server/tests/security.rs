//! The attack surface: guessing tokens is rate-limited per address, and no request reaches a
//! file outside the data directory through a symbolic link planted in it.

mod common;

use common::{CLIENT, TestServer, WORKER};

#[test]
fn unknown_tokens_lock_the_address_out() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start_with(dir.path(), |c| c.auth_failures_per_minute = 5);
    let h = server.http();
    // Missing or malformed Authorization is no guess: never counted.
    for _ in 0..10 {
        assert_eq!(h.send("GET", "/v1/jobs", None, &[], Vec::new()).status, 401);
    }
    assert_eq!(h.get("/v1/jobs", CLIENT).status, 200);
    for i in 0..5 {
        let r = h.get("/v1/jobs", &format!("guess-{i}"));
        assert_eq!(r.status, 401, "{}", r.text());
    }
    // Past the limit every request from the address is refused, the right token included
    // (else a right guess would still show), on every scope.
    for token in [CLIENT, WORKER, "guess-6"] {
        let path = if token == WORKER {
            "/v1/workers"
        } else {
            "/v1/jobs"
        };
        let r = h.send("POST", path, Some(token), &[], b"{}".to_vec());
        assert_eq!(r.status, 429, "{}", r.text());
        assert_eq!(r.error_code(), "too_many_auth_failures");
        let wait: u64 = r.header("retry-after").unwrap().parse().unwrap();
        assert!((1..=60).contains(&wait), "Retry-After {wait}");
    }
    // Unauthenticated routes stay up.
    assert_eq!(h.get("/healthz", "").status, 200);
    server.stop();
}

#[test]
fn a_limit_of_zero_counts_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start_with(dir.path(), |c| c.auth_failures_per_minute = 0);
    let h = server.http();
    for i in 0..50 {
        assert_eq!(h.get("/v1/jobs", &format!("guess-{i}")).status, 401);
    }
    assert_eq!(h.get("/v1/jobs", CLIENT).status, 200);
    server.stop();
}

#[cfg(unix)]
#[test]
fn planted_symbolic_links_are_never_followed() {
    if comvs_server::testing::on_object_store() {
        eprintln!(
            "skipped on an object store: the data directory holds no files to plant links among"
        );
        return;
    }
    use std::os::unix::fs::symlink;
    let dir = tempfile::tempdir().unwrap();
    let outside = tempfile::tempdir().unwrap();
    std::fs::write(outside.path().join("secret.txt"), "secret").unwrap();
    let server = TestServer::start(dir.path());
    let h = server.http();
    let sample = comvs_core::testing::sample();

    // Upload: input/images → a directory outside. Nothing is written there.
    let job = h.create(&common::capture_request(&sample, common::sample_options()));
    let input = dir.path().join("jobs").join(&job.id).join("input");
    symlink(outside.path(), input.join("images")).unwrap();
    let r = h.upload(&job.id, "images/0000.png", vec![0; 16]);
    assert_eq!(r.status, 400, "{}", r.text());
    assert_eq!(r.error_code(), "bad_path");
    assert!(r.text().contains("symbolic link"), "{}", r.text());
    assert_eq!(std::fs::read_dir(outside.path()).unwrap().count(), 1);
    std::fs::remove_file(input.join("images")).unwrap();

    // Commit: validation never reads a capture holding a link.
    let job = h.upload_capture(&sample, serde_json::json!({"max_size": 64}));
    let input = dir.path().join("jobs").join(&job.id).join("input");
    let first = input.join("images/0000.png");
    std::fs::remove_file(&first).unwrap();
    symlink(outside.path().join("secret.txt"), &first).unwrap();
    let r = h.post(
        &format!("/v1/jobs/{}/commit", job.id),
        CLIENT,
        &serde_json::json!({}),
    );
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(r.text().contains("images/0000.png"), "{}", r.text());

    // Downloads: an artifact replaced by a link to a file outside is not served, to the
    // client or the worker; an input replaced so is not served to the worker.
    let worker = h.register();
    let (id, lease) = common::queued_and_leased(&h, &worker);
    let lease = lease["lease_id"].as_str().unwrap().to_owned();
    assert_eq!(h.upload_artifact(&lease, "mesh.glb", b"glb").status, 201);
    let artifact = dir.path().join("jobs").join(&id).join("artifacts/mesh.glb");
    std::fs::remove_file(&artifact).unwrap();
    symlink(outside.path().join("secret.txt"), &artifact).unwrap();
    for (path, token) in [
        (format!("/v1/jobs/{id}/artifacts/mesh.glb"), CLIENT),
        (format!("/v1/leases/{lease}/artifacts/mesh.glb"), WORKER),
    ] {
        let r = h.get(&path, token);
        assert_eq!(r.status, 400, "{path}: {}", r.text());
        assert!(!r.text().contains("secret"));
    }
    let input = dir
        .path()
        .join("jobs")
        .join(&id)
        .join("input/images/0004.png");
    std::fs::remove_file(&input).unwrap();
    symlink(outside.path().join("secret.txt"), &input).unwrap();
    let r = h.get(&format!("/v1/leases/{lease}/files/images/0004.png"), WORKER);
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(!r.text().contains("secret"));
    server.stop();
}

/// Request heads hyper would refuse with an empty body get JSON errors like every other
/// refusal; the connection is closed after the answer.
#[test]
fn malformed_request_heads_get_json_errors() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let server = TestServer::start(dir.path());
    let addr = server.url.strip_prefix("http://").unwrap().to_owned();
    let raw = |head: String| -> (u16, serde_json::Value) {
        let mut tcp = std::net::TcpStream::connect(&addr).unwrap();
        tcp.set_read_timeout(Some(std::time::Duration::from_secs(10)))
            .unwrap();
        tcp.write_all(head.as_bytes()).unwrap();
        let mut answer = Vec::new();
        let _ = tcp.read_to_end(&mut answer);
        let text = String::from_utf8_lossy(&answer).into_owned();
        let status = text.split_whitespace().nth(1).unwrap().parse().unwrap();
        let body = text.split("\r\n\r\n").nth(1).unwrap_or("");
        (
            status,
            serde_json::from_str(body).unwrap_or_else(|_| panic!("not JSON: {text:?}")),
        )
    };
    let put = |length: &str| {
        format!(
            "PUT /v1/jobs/x/files/a.png HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {CLIENT}\r\n\
             Content-Length: {length}\r\n\r\n"
        )
    };
    for (length, status, code) in [
        ("-1", 400, "bad_request"),
        ("12a", 400, "bad_request"),
        ("18446744073709551615", 413, "too_large"),
        ("99999999999999999999999", 413, "too_large"),
    ] {
        let (got, body) = raw(put(length));
        assert_eq!(
            (got, body["error"]["code"].as_str()),
            (status, Some(code)),
            "{length}: {body}"
        );
        assert!(
            body["error"]["message"]
                .as_str()
                .unwrap()
                .contains("Content-Length")
        );
    }
    let big = format!(
        "GET /v1/jobs HTTP/1.1\r\nHost: {addr}\r\nX-Filler: {}\r\n\r\n",
        "a".repeat(80 << 10)
    );
    let (got, body) = raw(big);
    assert_eq!(
        (got, body["error"]["code"].as_str()),
        (431, Some("headers_too_large"))
    );
    // A well-formed request on the same server is untouched.
    assert_eq!(server.http().get("/v1/jobs", CLIENT).status, 200);
    server.stop();
}
