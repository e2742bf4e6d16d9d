//! A real server on 127.0.0.1 (own tokio runtime on a thread, temporary data directory) and
//! a small blocking HTTP helper for the API tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use comvs_core::checksum::sha256_file;
use comvs_core::wire::api::{CreateJob, FileSpec, Job};
use comvs_server::Config;
use serde_json::Value;

pub const CLIENT: &str = "client-test-token";
pub const WORKER: &str = "worker-test-token";

pub struct TestServer {
    pub url: String,
    pub data: PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TestServer {
    pub fn start(data: &Path) -> Self {
        Self::start_with(data, |_| {})
    }

    pub fn start_with(data: &Path, tweak: impl FnOnce(&mut Config)) -> Self {
        let mut config = Config::new(data);
        config.database = comvs_server::testing::database_for(data);
        config.artifacts = comvs_server::testing::artifacts_for(data);
        config.client_tokens = vec![CLIENT.into()];
        config.worker_tokens = vec![WORKER.into()];
        config.retry_backoff = Duration::from_millis(100);
        tweak(&mut config);
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let state = comvs_server::open(config).await.unwrap();
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
                addr_tx.send(listener.local_addr().unwrap()).unwrap();
                comvs_server::serve(state, listener, async {
                    let _ = stop_rx.await;
                })
                .await
                .unwrap();
            });
        });
        let addr = addr_rx.recv_timeout(Duration::from_secs(30)).unwrap();
        TestServer {
            url: format!("http://{addr}"),
            data: data.to_path_buf(),
            stop: Some(stop_tx),
            thread: Some(thread),
        }
    }

    pub fn http(&self) -> Http {
        Http::new(&self.url)
    }

    /// Stops the server (open connections are dropped with the runtime).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

pub struct Reply {
    pub status: u16,
    pub headers: ureq::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|_| {
            panic!(
                "not JSON ({}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    pub fn job(&self) -> Job {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "not a job ({}): {e}: {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name).and_then(|v| v.to_str().ok())
    }

    /// The error code of a JSON error body, checking its shape.
    pub fn error_code(&self) -> String {
        let v = self.json();
        let e = &v["error"];
        assert!(e["message"].as_str().is_some_and(|m| !m.is_empty()), "{v}");
        e["code"].as_str().expect("error.code").to_owned()
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

pub struct Http {
    base: String,
    agent: ureq::Agent,
}

impl Http {
    pub fn new(base: &str) -> Self {
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(60)))
            // A fresh connection per request: a test never trips over a pooled connection
            // the server closed after an early (error) response.
            .max_idle_connections(0)
            .build()
            .into();
        Http {
            base: base.to_owned(),
            agent,
        }
    }

    pub fn send(
        &self,
        method: &str,
        path: &str,
        token: Option<&str>,
        headers: &[(&str, &str)],
        body: Vec<u8>,
    ) -> Reply {
        let mut b = ureq::http::Request::builder()
            .method(method)
            .uri(format!("{}{path}", self.base));
        if let Some(t) = token {
            b = b.header("Authorization", format!("Bearer {t}"));
        }
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        let mut resp = self
            .agent
            .run(b.body(body).unwrap())
            .unwrap_or_else(|e| panic!("{method} {path}: {e}"));
        let status = resp.status().as_u16();
        let headers = resp.headers().clone();
        let mut body = Vec::new();
        std::io::Read::read_to_end(&mut resp.body_mut().as_reader(), &mut body).unwrap();
        Reply {
            status,
            headers,
            body,
        }
    }

    /// POSTs a body the server is expected to refuse before reading all of it (413). A
    /// client library stops at the broken pipe when the server answers early and closes;
    /// this one, like curl, writes on another thread, ignores the write error and reads the
    /// answer that arrived.
    pub fn post_refused_early(&self, path: &str, token: &str, body: &Value) -> Reply {
        self.send_refused_early(
            "POST",
            path,
            token,
            "Content-Type: application/json\r\n",
            serde_json::to_vec(body).unwrap(),
        )
    }

    /// [`Http::post_refused_early`] for any method; `headers` are extra `Name: value\r\n` lines.
    pub fn send_refused_early(
        &self,
        method: &str,
        path: &str,
        token: &str,
        headers: &str,
        body: Vec<u8>,
    ) -> Reply {
        use std::io::{Read, Write};
        let addr = self.base.strip_prefix("http://").unwrap().to_owned();
        let mut tcp = std::net::TcpStream::connect(&addr).unwrap();
        tcp.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let head = format!(
            "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\
             {headers}Content-Length: {}\r\nConnection: close\r\n\r\n",
            body.len()
        );
        let mut writer = tcp.try_clone().unwrap();
        let sender = std::thread::spawn(move || {
            let _ = writer
                .write_all(head.as_bytes())
                .and_then(|_| writer.write_all(&body));
        });
        let mut raw = Vec::new();
        let mut buf = [0u8; 8192];
        // Read until the end of the answer; a reset after it has arrived is the early close.
        loop {
            match tcp.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => raw.extend_from_slice(&buf[..n]),
                Err(_) if !raw.is_empty() => break,
                Err(e) => panic!("{method} {path}: no answer: {e}"),
            }
            if answer_complete(&raw) {
                break;
            }
        }
        let _ = tcp.shutdown(std::net::Shutdown::Both);
        let _ = sender.join();
        parse_answer(&raw).unwrap_or_else(|| {
            panic!(
                "{method} {path}: not an HTTP answer: {}",
                String::from_utf8_lossy(&raw)
            )
        })
    }

    pub fn get(&self, path: &str, token: &str) -> Reply {
        self.send("GET", path, Some(token), &[], Vec::new())
    }

    pub fn post(&self, path: &str, token: &str, body: &Value) -> Reply {
        self.send(
            "POST",
            path,
            Some(token),
            &[("content-type", "application/json")],
            serde_json::to_vec(body).unwrap(),
        )
    }

    pub fn put(&self, path: &str, token: &str, headers: &[(&str, &str)], body: Vec<u8>) -> Reply {
        self.send("PUT", path, Some(token), headers, body)
    }

    // ---- client helpers ------------------------------------------------------------------

    pub fn create(&self, req: &CreateJob) -> Job {
        let r = self.post("/v1/jobs", CLIENT, &serde_json::to_value(req).unwrap());
        assert_eq!(r.status, 201, "{}", r.text());
        r.job()
    }

    pub fn upload(&self, job: &str, path: &str, bytes: Vec<u8>) -> Reply {
        self.put(&format!("/v1/jobs/{job}/files/{path}"), CLIENT, &[], bytes)
    }

    /// Creates a job for the capture at `root` and uploads all of it.
    pub fn upload_capture(&self, root: &Path, options: Value) -> Job {
        let req = capture_request(root, options);
        let job = self.create(&req);
        for f in &req.files {
            let r = self.upload(&job.id, &f.path, std::fs::read(root.join(&f.path)).unwrap());
            assert_eq!(r.status, 200, "{}", r.text());
        }
        job
    }

    pub fn job(&self, id: &str) -> Job {
        let r = self.get(&format!("/v1/jobs/{id}"), CLIENT);
        assert_eq!(r.status, 200, "{}", r.text());
        r.job()
    }

    // ---- worker helpers ------------------------------------------------------------------

    pub fn register(&self) -> String {
        let r = self.post("/v1/workers", WORKER, &serde_json::json!({"name": "test"}));
        assert_eq!(r.status, 201, "{}", r.text());
        r.json()["id"].as_str().unwrap().to_owned()
    }

    pub fn lease(&self, worker: &str, wait_s: f64) -> Option<Value> {
        let r = self.send(
            "POST",
            &format!("/v1/workers/{worker}/lease?wait_s={wait_s}"),
            Some(WORKER),
            &[],
            Vec::new(),
        );
        match r.status {
            200 => Some(r.json()),
            204 => None,
            s => panic!("lease: {s} {}", r.text()),
        }
    }

    pub fn upload_artifact(&self, lease: &str, path: &str, bytes: &[u8]) -> Reply {
        let sha = comvs_core::checksum::sha256_hex(bytes);
        self.put(
            &format!("/v1/leases/{lease}/artifacts/{path}"),
            WORKER,
            &[("x-content-sha256", &sha)],
            bytes.to_vec(),
        )
    }
}

/// The create request for every file of the capture at `root`.
pub fn capture_request(root: &Path, options: Value) -> CreateJob {
    let capture =
        comvs_core::scene::Capture::open_with(root, comvs_core::scene::ImageCheck::Header)
            .expect("valid capture");
    let files = capture
        .input_files()
        .into_iter()
        .map(|p| {
            let full = root.join(&p);
            FileSpec {
                size: std::fs::metadata(&full).unwrap().len(),
                sha256: sha256_file(&full).unwrap(),
                path: p,
            }
        })
        .collect();
    CreateJob {
        name: Some("test".into()),
        options: serde_json::from_value(options).unwrap(),
        files,
        max_attempts: None,
    }
}

/// Polls until `f` holds (or panics after `secs`).
pub fn wait_until(secs: f64, what: &str, mut f: impl FnMut() -> bool) {
    let t = std::time::Instant::now();
    while !f() {
        assert!(
            t.elapsed().as_secs_f64() < secs,
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub fn sample_options() -> serde_json::Value {
    serde_json::json!({"preset": "fast", "max_size": 128})
}

/// Commits the sample and leases it: (job id, lease JSON).
pub fn queued_and_leased(h: &Http, worker: &str) -> (String, serde_json::Value) {
    let job = h.upload_capture(&comvs_core::testing::sample(), sample_options());
    let r = h.post(
        &format!("/v1/jobs/{}/commit", job.id),
        CLIENT,
        &serde_json::json!({}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let lease = h.lease(worker, 5.0).expect("a lease");
    assert_eq!(lease["job_id"], job.id.as_str());
    (job.id, lease)
}

fn split_head(raw: &[u8]) -> Option<(&[u8], &[u8])> {
    let at = raw.windows(4).position(|w| w == b"\r\n\r\n")?;
    Some((&raw[..at], &raw[at + 4..]))
}

fn content_length(head: &[u8]) -> Option<usize> {
    String::from_utf8_lossy(head).lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.trim()
            .eq_ignore_ascii_case("content-length")
            .then(|| v.trim().parse().ok())?
    })
}

fn answer_complete(raw: &[u8]) -> bool {
    split_head(raw)
        .and_then(|(head, body)| Some(body.len() >= content_length(head)?))
        .unwrap_or(false)
}

/// Status, headers and body of a raw HTTP/1.1 answer (Content-Length framed or to EOF).
fn parse_answer(raw: &[u8]) -> Option<Reply> {
    let (head, body) = split_head(raw)?;
    let text = String::from_utf8_lossy(head).into_owned();
    let mut lines = text.lines();
    let status = lines.next()?.split_whitespace().nth(1)?.parse().ok()?;
    let mut headers = ureq::http::HeaderMap::new();
    for l in lines {
        let (k, v) = l.split_once(':')?;
        headers.append(
            ureq::http::HeaderName::from_bytes(k.trim().as_bytes()).ok()?,
            ureq::http::HeaderValue::from_str(v.trim()).ok()?,
        );
    }
    let n = content_length(head).unwrap_or(body.len()).min(body.len());
    Some(Reply {
        status,
        headers,
        body: body[..n].to_vec(),
    })
}
