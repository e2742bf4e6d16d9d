//! HTTP client of the CoMVS-GS service, for `comvs submit` (client routes) and the worker
//! process (worker routes). Blocking (ureq): both callers are simple loops.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::time::Duration;

use comvs_core::wire::api::{
    CheckpointRequest, Complete, CreateJob, ErrorBody, Fail, Heartbeat, HeartbeatReply, Job, Lease,
    RegisterWorker, Worker,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The server answered with an error body.
    #[error("{status} {code}: {message}")]
    Api {
        status: u16,
        code: String,
        message: String,
        /// The full error body (capture problems for `invalid_capture`); boxed to keep the
        /// error small on the happy path.
        body: Option<Box<ErrorBody>>,
    },
    #[error("cannot reach the server: {0}")]
    Transport(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl RemoteError {
    pub fn code(&self) -> Option<&str> {
        match self {
            RemoteError::Api { code, .. } => Some(code),
            _ => None,
        }
    }

    pub fn status(&self) -> Option<u16> {
        match self {
            RemoteError::Api { status, .. } => Some(*status),
            _ => None,
        }
    }
}

fn transport(e: ureq::Error) -> RemoteError {
    RemoteError::Transport(e.to_string())
}

pub struct Remote {
    base: String,
    token: String,
    agent: ureq::Agent,
}

/// Percent-encodes each component of a relative path for a URL (`/` separators kept).
pub fn url_path(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for b in path.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => {
                out.push(b as char)
            }
            _ => out.push_str(&format!("%{b:02X}")),
        }
    }
    out
}

type Resp = ureq::http::Response<ureq::Body>;

impl Remote {
    pub fn new(base: &str, token: &str) -> Self {
        let agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs(10)))
            .build()
            .into();
        Self {
            base: base.trim_end_matches('/').to_owned(),
            token: token.to_owned(),
            agent,
        }
    }

    pub fn base(&self) -> &str {
        &self.base
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn auth(&self) -> String {
        format!("Bearer {}", self.token)
    }

    /// Turns non-2xx answers into [`RemoteError::Api`].
    fn check(mut resp: Resp) -> Result<Resp, RemoteError> {
        let status = resp.status().as_u16();
        if (200..300).contains(&status) {
            return Ok(resp);
        }
        let text = resp.body_mut().read_to_string().unwrap_or_default();
        let body: Option<Box<ErrorBody>> = serde_json::from_str(&text).ok();
        let (code, message) = match &body {
            Some(b) => (b.error.code.clone(), b.error.message.clone()),
            None => ("http_error".to_owned(), text),
        };
        Err(RemoteError::Api {
            status,
            code,
            message,
            body,
        })
    }

    fn json<T: DeserializeOwned>(mut resp: Resp) -> Result<T, RemoteError> {
        resp.body_mut()
            .read_json()
            .map_err(|e| RemoteError::Transport(format!("bad response body: {e}")))
    }

    fn post<B: Serialize, T: DeserializeOwned>(
        &self,
        path: &str,
        body: &B,
    ) -> Result<T, RemoteError> {
        let resp = self
            .agent
            .post(self.url(path))
            .header("Authorization", self.auth())
            .send_json(body)
            .map_err(transport)?;
        Self::json(Self::check(resp)?)
    }

    fn post_empty(&self, path: &str, body: &impl Serialize) -> Result<Resp, RemoteError> {
        let resp = self
            .agent
            .post(self.url(path))
            .header("Authorization", self.auth())
            .send_json(body)
            .map_err(transport)?;
        Self::check(resp)
    }

    fn get<T: DeserializeOwned>(&self, path: &str) -> Result<T, RemoteError> {
        let resp = self
            .agent
            .get(self.url(path))
            .header("Authorization", self.auth())
            .call()
            .map_err(transport)?;
        Self::json(Self::check(resp)?)
    }

    // ---- client routes -------------------------------------------------------------------

    pub fn create_job(&self, req: &CreateJob, idempotency_key: &str) -> Result<Job, RemoteError> {
        let resp = self
            .agent
            .post(self.url("/v1/jobs"))
            .header("Authorization", self.auth())
            .header("Idempotency-Key", idempotency_key)
            .send_json(req)
            .map_err(transport)?;
        Self::json(Self::check(resp)?)
    }

    pub fn job(&self, id: &str) -> Result<Job, RemoteError> {
        self.get(&format!("/v1/jobs/{id}"))
    }

    pub fn commit(&self, id: &str) -> Result<Job, RemoteError> {
        self.post(&format!("/v1/jobs/{id}/commit"), &serde_json::json!({}))
    }

    /// Bytes of `path` the server already has (`Upload-Offset`), and whether it is complete.
    pub fn upload_offset(&self, id: &str, path: &str) -> Result<(u64, bool), RemoteError> {
        let resp = self
            .agent
            .head(self.url(&format!("/v1/jobs/{id}/files/{}", url_path(path))))
            .header("Authorization", self.auth())
            .call()
            .map_err(transport)?;
        let resp = Self::check(resp)?;
        let header = |n: &str| {
            resp.headers()
                .get(n)
                .and_then(|v| v.to_str().ok())
                .map(str::to_owned)
        };
        let offset = header("upload-offset")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        Ok((offset, header("upload-complete").as_deref() == Some("true")))
    }

    /// Uploads `file` from byte `offset` (resuming what the server has), reporting bytes
    /// sent through `on_bytes`.
    pub fn upload_file(
        &self,
        id: &str,
        path: &str,
        file: &Path,
        size: u64,
        offset: u64,
        on_bytes: &mut dyn FnMut(u64),
    ) -> Result<(), RemoteError> {
        let io = |source| RemoteError::Io {
            path: file.display().to_string(),
            source,
        };
        let mut f = std::fs::File::open(file).map_err(io)?;
        f.seek(SeekFrom::Start(offset)).map_err(io)?;
        let mut reader = Counting {
            inner: f.take(size - offset),
            on_bytes,
        };
        let mut req = self
            .agent
            .put(self.url(&format!("/v1/jobs/{id}/files/{}", url_path(path))))
            .header("Authorization", self.auth());
        if offset > 0 {
            req = req.header(
                "Content-Range",
                format!("bytes {offset}-{}/{size}", size.saturating_sub(1)),
            );
        }
        let resp = req
            .send(ureq::SendBody::from_reader(&mut reader))
            .map_err(transport)?;
        Self::check(resp).map(|_| ())
    }

    pub fn download(&self, url_path_: &str, dest: &Path) -> Result<u64, RemoteError> {
        let resp = self
            .agent
            .get(self.url(url_path_))
            .header("Authorization", self.auth())
            .call()
            .map_err(transport)?;
        let mut resp = Self::check(resp)?;
        let io = |source| RemoteError::Io {
            path: dest.display().to_string(),
            source,
        };
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let tmp = dest.with_extension("download");
        let mut out = std::fs::File::create(&tmp).map_err(io)?;
        let n = std::io::copy(&mut resp.body_mut().as_reader(), &mut out)
            .map_err(|e| RemoteError::Transport(format!("download {url_path_}: {e}")))?;
        out.sync_all().map_err(io)?;
        std::fs::rename(&tmp, dest).map_err(io)?;
        Ok(n)
    }

    // ---- worker routes -------------------------------------------------------------------

    pub fn register(&self, req: &RegisterWorker) -> Result<Worker, RemoteError> {
        self.post("/v1/workers", req)
    }

    /// A lease, or None when no job came within `wait_s`.
    pub fn lease(&self, worker: &str, wait_s: f64) -> Result<Option<Lease>, RemoteError> {
        let resp = self
            .agent
            .post(self.url(&format!("/v1/workers/{worker}/lease?wait_s={wait_s}")))
            .header("Authorization", self.auth())
            .send_empty()
            .map_err(transport)?;
        let resp = Self::check(resp)?;
        if resp.status().as_u16() == 204 {
            return Ok(None);
        }
        Self::json(resp).map(Some)
    }

    pub fn heartbeat(&self, lease: &str, hb: &Heartbeat) -> Result<HeartbeatReply, RemoteError> {
        self.post(&format!("/v1/leases/{lease}/heartbeat"), hb)
    }

    pub fn upload_artifact(&self, lease: &str, path: &str, file: &Path) -> Result<(), RemoteError> {
        let io = |source| RemoteError::Io {
            path: file.display().to_string(),
            source,
        };
        let sha = comvs_core::checksum::sha256_file(file).map_err(io)?;
        let f = std::fs::File::open(file).map_err(io)?;
        let resp = self
            .agent
            .put(self.url(&format!("/v1/leases/{lease}/artifacts/{}", url_path(path))))
            .header("Authorization", self.auth())
            .header("X-Content-Sha256", &sha)
            .send(&f)
            .map_err(transport)?;
        Self::check(resp).map(|_| ())
    }

    pub fn checkpoint(&self, lease: &str, req: &CheckpointRequest) -> Result<(), RemoteError> {
        self.post_empty(&format!("/v1/leases/{lease}/checkpoint"), req)
            .map(|_| ())
    }

    pub fn complete(&self, lease: &str, req: &Complete) -> Result<Job, RemoteError> {
        self.post(&format!("/v1/leases/{lease}/complete"), req)
    }

    pub fn fail(&self, lease: &str, req: &Fail) -> Result<Job, RemoteError> {
        self.post(&format!("/v1/leases/{lease}/fail"), req)
    }
}

struct Counting<'a, R> {
    inner: R,
    on_bytes: &'a mut dyn FnMut(u64),
}

impl<R: Read> Read for Counting<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        (self.on_bytes)(n as u64);
        Ok(n)
    }
}
