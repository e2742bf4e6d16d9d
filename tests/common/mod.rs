//! What the end-to-end tests share: a child process killed on drop, and the server process.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::{Value, json};

/// A child process, SIGKILLed and reaped on drop.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `e2e-server` on `listen` (`127.0.0.1:0`: any port) with one client and one worker
/// token; returns it once it listens, and its URL. A server that does not start (a store that
/// fails its integrity check, say) panics with what it printed.
pub fn server(data: &Path, listen: &str, tokens: (&str, &str), extra: &[&str]) -> (Proc, String) {
    server_sharing(data, data, listen, tokens, extra)
}

/// [`server`] on data directory `data` with the stores (the PostgreSQL database and the
/// object-store prefix the tests give) of the one on `shared`: another replica of it.
pub fn server_sharing(
    data: &Path,
    shared: &Path,
    listen: &str,
    (client, worker): (&str, &str),
    extra: &[&str],
) -> (Proc, String) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_e2e-server"));
    if let Some(db) = comvs_server::testing::database_for(shared) {
        command.args(["--database", &db]);
    }
    if let Some(artifacts) = comvs_server::testing::artifacts_for(shared) {
        command.args(["--artifacts", &artifacts]);
    }
    let mut child = command
        .arg("--data")
        .arg(data)
        .args(["--listen", listen])
        .args(["--client-token", client, "--worker-token", worker])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let url = comvs_server::testing::listening_url(&mut child);
    (Proc(child), url)
}

/// A client that answers every status (no error for 4xx/5xx), with a 20 s limit per request
/// and no connection reuse (the server may be killed between any two requests).
pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(20)))
        .max_idle_connections(0)
        .build()
        .into()
}

/// One request with a JSON or raw body; `None` when the server did not answer (killed
/// mid-request, or down).
pub fn call(
    method: &str,
    url: &str,
    token: &str,
    json_body: Option<&Value>,
    raw: Option<Vec<u8>>,
) -> Option<(u16, Value)> {
    let b = ureq::http::Request::builder()
        .method(method)
        .uri(url)
        .header("Authorization", format!("Bearer {token}"));
    let req = match (json_body, raw) {
        (Some(v), _) => b
            .header("content-type", "application/json")
            .body(serde_json::to_vec(v).unwrap()),
        (None, Some(bytes)) => b.body(bytes),
        (None, None) => b.body(Vec::new()),
    }
    .unwrap();
    let mut resp = agent().run(req).ok()?;
    let status = resp.status().as_u16();
    let mut body = Vec::new();
    std::io::Read::read_to_end(&mut resp.body_mut().as_reader(), &mut body).ok()?;
    Some((status, serde_json::from_slice(&body).unwrap_or(Value::Null)))
}

/// The bundled sample's input files: (path in the capture, bytes).
pub fn sample_files() -> Vec<(String, Vec<u8>)> {
    let root = comvs_core::testing::sample();
    let capture =
        comvs_core::scene::Capture::open_with(&root, comvs_core::scene::ImageCheck::Header)
            .unwrap();
    capture
        .input_files()
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(root.join(&p)).unwrap();
            (p, bytes)
        })
        .collect()
}

/// A job-creation body declaring `files` with `options`.
pub fn create_request(options: &Value, files: &[(String, Vec<u8>)]) -> Value {
    let specs: Vec<Value> = files
        .iter()
        .map(|(p, b)| {
            json!({"path": p, "size": b.len(), "sha256": comvs_core::checksum::sha256_hex(b)})
        })
        .collect();
    json!({"options": options, "files": specs})
}
