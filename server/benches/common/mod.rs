//! What the server benchmarks share: the server process, the HTTP client, job creation and
//! `wrk`.
#![allow(dead_code)]

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};

use comvs_core::checksum::Sha256Hasher;
use serde_json::json;

pub const TOKEN: &str = "bench-token";
pub const WORKER_TOKEN: &str = "bench-worker-token";

/// A `comvs-server` on a free loopback port with the bench tokens, its store at `database`
/// (`None`: SQLite in `data`) and its files at `artifacts` (`None`: in `data`); the process
/// and its URL.
pub fn start_server(
    data: &Path,
    database: Option<&str>,
    artifacts: Option<&str>,
) -> (Child, String) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_comvs-server"));
    if let Some(db) = database {
        command.args(["--database", db]);
    }
    if let Some(a) = artifacts {
        command.args(["--artifacts", a]);
    }
    let mut server = command
        .arg("--data")
        .arg(data)
        .args(["--listen", "127.0.0.1:0", "--client-token", TOKEN])
        .args(["--worker-token", WORKER_TOKEN])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let url = comvs_server::testing::listening_url(&mut server);
    (server, url)
}

pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into()
}

/// One JSON request with a bearer token: (status, JSON body or null).
pub fn call(
    method: &str,
    url: &str,
    token: &str,
    body: &serde_json::Value,
) -> (u16, serde_json::Value) {
    let req = ureq::http::Request::builder()
        .method(method)
        .uri(url)
        .header("Authorization", format!("Bearer {token}"))
        .header("content-type", "application/json")
        .body(serde_json::to_vec(body).unwrap())
        .unwrap();
    let mut r = agent().run(req).unwrap();
    let status = r.status().as_u16();
    let v = r.body_mut().read_json().unwrap_or(serde_json::Value::Null);
    (status, v)
}

pub fn create_job(url: &str, size: u64, sha: &str) -> String {
    let body = json!({"files": [{"path": "big.bin", "size": size, "sha256": sha}]});
    let mut r = agent()
        .post(format!("{url}/v1/jobs"))
        .header("Authorization", format!("Bearer {TOKEN}"))
        .send_json(&body)
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let v: serde_json::Value = r.body_mut().read_json().unwrap();
    v["id"].as_str().unwrap().to_owned()
}

pub struct WrkResult {
    pub rps: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub errors: String,
}

pub fn ms(s: &str) -> f64 {
    let (num, unit) = s.split_at(s.find(|c: char| c.is_alphabetic()).unwrap_or(s.len()));
    let v: f64 = num.parse().unwrap_or(f64::NAN);
    match unit {
        "us" => v / 1000.0,
        "ms" => v,
        "s" => v * 1000.0,
        _ => f64::NAN,
    }
}

pub fn wrk(target: &str, seconds: u32, connections: u32) -> Option<WrkResult> {
    let out = Command::new("wrk")
        .args([
            "-t2",
            &format!("-c{connections}"),
            &format!("-d{seconds}s"),
            "--latency",
        ])
        .args(["-H", &format!("Authorization: Bearer {TOKEN}")])
        .arg(target)
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let field = |prefix: &str| {
        text.lines()
            .map(str::trim)
            .find(|l| l.starts_with(prefix))
            .and_then(|l| l.split_whitespace().nth(1).map(str::to_owned))
    };
    let errors = text
        .lines()
        .filter(|l| l.contains("Non-2xx") || l.contains("Socket errors"))
        .collect::<Vec<_>>()
        .join("; ");
    Some(WrkResult {
        rps: field("Requests/sec:")?.parse().ok()?,
        p50_ms: ms(&field("50%")?),
        p99_ms: ms(&field("99%")?),
        errors,
    })
}

pub const BLOCK: usize = 1 << 20;

/// `len` bytes of a fixed pseudo-random 1 MiB block, repeated (upload bodies of any size).
pub struct Pattern {
    block: Vec<u8>,
    left: u64,
    pos: usize,
}

impl Pattern {
    pub fn new(len: u64) -> Self {
        let mut x = 0x9e3779b97f4a7c15u64;
        let block = (0..BLOCK)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect();
        Pattern {
            block,
            left: len,
            pos: 0,
        }
    }
}

impl Read for Pattern {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.left as usize).min(BLOCK - self.pos);
        buf[..n].copy_from_slice(&self.block[self.pos..self.pos + n]);
        self.pos = (self.pos + n) % BLOCK;
        self.left -= n as u64;
        Ok(n)
    }
}

pub fn sha_of_pattern(len: u64) -> String {
    let mut p = Pattern::new(len);
    let mut h = Sha256Hasher::new();
    let mut buf = vec![0u8; BLOCK];
    loop {
        let n = p.read(&mut buf).unwrap();
        if n == 0 {
            return h.finish_hex();
        }
        h.update(&buf[..n]);
    }
}

pub fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// Runs `work` while sampling the resident memory of process `pid` every 20 ms; returns its
/// result and the peak in MiB.
pub fn with_peak_rss<T>(pid: u32, work: impl FnOnce() -> T) -> (T, u64) {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let peak = Arc::new(AtomicU64::new(rss_kb(pid)));
    let done = Arc::new(AtomicBool::new(false));
    let sampler = {
        let (peak, done) = (peak.clone(), done.clone());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                peak.fetch_max(rss_kb(pid), Ordering::Relaxed);
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        })
    };
    let out = work();
    done.store(true, Ordering::Relaxed);
    sampler.join().unwrap();
    (out, peak.load(Ordering::Relaxed) / 1024)
}
