//! The file store in an S3-compatible object store (`--artifacts s3://BUCKET[/PREFIX]`), in
//! place of the data directory: the same layout (`jobs/{id}/input/…`, the uploaded capture;
//! `jobs/{id}/artifacts/…`, what workers upload: checkpoints and results) as objects, so
//! server replicas need no shared volume. Everything streams both ways: bodies go out in
//! parts as they arrive ([`BufWriter`], at most [`PART_BYTES`] × 2 buffered per request), and
//! downloads pass the store's ranged GET through.
//!
//! A client's resumable upload may continue on any replica: each request's bytes become one
//! object `jobs/{id}/uploads/{digest of the path}/{offset, 20 digits}`, written only once
//! complete (a replica killed mid-request leaves nothing half-written). What the server has
//! received is where those parts stop being contiguous; at the last byte they are joined,
//! hashed, into `jobs/{id}/input/{path}` and removed. An artifact streams straight to its
//! key and becomes visible only when its checksum and lease have been checked.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use comvs_core::checksum::Sha256Hasher;
use futures_util::{StreamExt, TryStreamExt};
use object_store::aws::AmazonS3Builder;
use object_store::buffered::BufWriter;
use object_store::path::Path as Key;
use object_store::{GetOptions, GetRange, ObjectStore, ObjectStoreExt};
use tokio::io::AsyncWriteExt;

use crate::api::stream::StreamError;
use crate::error::{ApiError, ApiResult};

/// Bytes per part of a multipart upload (S3 takes parts of 5 MiB and more but for the last).
pub const PART_BYTES: usize = 8 << 20;

#[derive(Debug, thiserror::Error)]
pub enum ObjectsError {
    #[error("--artifacts {url:?}: {why}")]
    BadUrl { url: String, why: String },
    #[error("object store {url}: {source}")]
    Store {
        url: String,
        #[source]
        source: object_store::Error,
    },
}

/// One uploaded part of a client's file: bytes `start..start + size`.
#[derive(Debug, Clone)]
struct Part {
    start: u64,
    size: u64,
    key: Key,
}

pub struct Objects {
    store: Arc<dyn ObjectStore>,
    /// `PREFIX` of `s3://BUCKET/PREFIX` (may be empty).
    root: Key,
    /// `s3://BUCKET/PREFIX`, for messages.
    pub url: String,
}

impl std::fmt::Debug for Objects {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Objects({})", self.url)
    }
}

/// A request body on its way into the store: its first `skip` bytes dropped (already
/// stored), at most `limit` kept, fed to `hasher` and counted in `counter` as they pass.
pub struct Incoming<'a> {
    pub body: Body,
    pub skip: u64,
    pub limit: u64,
    pub hasher: Option<&'a mut Sha256Hasher>,
    pub counter: &'a AtomicU64,
}

/// An object being written: visible under its key once [`Pending::commit`] returns, never
/// when aborted.
pub struct Pending {
    writer: BufWriter,
}

impl Pending {
    pub async fn commit(mut self) -> std::io::Result<()> {
        self.writer.shutdown().await
    }

    pub async fn abort(mut self) {
        if let Err(e) = self.writer.abort().await {
            tracing::warn!("aborting an object upload: {e}");
        }
    }
}

fn store_error(e: object_store::Error) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "object_store_unavailable",
        format!("object store: {e}"),
    )
}

impl Objects {
    /// Opens `s3://BUCKET[/PREFIX]`. Endpoint, region and credentials come from the standard
    /// `AWS_*` variables (`AWS_ENDPOINT_URL` for MinIO, Ceph, Garage and the like; an
    /// `http://` endpoint is allowed as given). The bucket must exist; it is checked here.
    pub async fn open(url: &str) -> Result<Self, ObjectsError> {
        // The TLS stack needs its crypto provider chosen once per process; ring is the one
        // built in (another already installed is fine). Deprecated only for lacking
        // post-quantum key exchange; the alternative, aws-lc-rs, needs cmake and a long C
        // build on every machine that builds the server.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        let bad = |why: &str| ObjectsError::BadUrl {
            url: url.to_owned(),
            why: why.to_owned(),
        };
        let rest = url
            .strip_prefix("s3://")
            .ok_or_else(|| bad("expected s3://BUCKET[/PREFIX]"))?;
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        if bucket.is_empty() {
            return Err(bad("no bucket"));
        }
        let mut builder = AmazonS3Builder::from_env().with_bucket_name(bucket);
        let endpoint = std::env::var("AWS_ENDPOINT_URL")
            .or_else(|_| std::env::var("AWS_ENDPOINT"))
            .unwrap_or_default();
        if endpoint.starts_with("http://") {
            builder = builder.with_allow_http(true);
        }
        let store = builder.build().map_err(|e| ObjectsError::Store {
            url: url.to_owned(),
            source: e,
        })?;
        let root = Key::parse(prefix.trim_matches('/')).map_err(|e| bad(&e.to_string()))?;
        let objects = Self {
            store: Arc::new(store),
            root,
            url: url.trim_end_matches('/').to_owned(),
        };
        objects.probe().await.map_err(|e| ObjectsError::Store {
            url: url.to_owned(),
            source: e,
        })?;
        Ok(objects)
    }

    /// Writes and removes a small object: the store answers and takes writes (readiness).
    pub async fn probe(&self) -> object_store::Result<()> {
        let key = self.key(&[".ready-probe"]);
        self.store.put(&key, "ok".into()).await?;
        self.store.delete(&key).await
    }

    fn key(&self, parts: &[&str]) -> Key {
        let mut key = self.root.clone();
        for p in parts {
            for segment in p.split('/') {
                key = key.clone().join(segment);
            }
        }
        key
    }

    /// `jobs/{id}/input/{rel}`: an uploaded capture file.
    pub fn input_key(&self, id: &str, rel: &str) -> Key {
        self.key(&["jobs", id, "input", rel])
    }

    /// `jobs/{id}/artifacts/{rel}`: a file a worker uploaded.
    pub fn artifact_key(&self, id: &str, rel: &str) -> Key {
        self.key(&["jobs", id, "artifacts", rel])
    }

    /// Where the parts of `rel`'s upload go: named by a digest of the path, so no path's parts
    /// can be taken for another's (`a` and `a/b` are both valid paths).
    fn parts_prefix(&self, id: &str, rel: &str) -> Key {
        let digest = comvs_core::checksum::sha256_hex(rel.as_bytes());
        self.key(&["jobs", id, "uploads", &digest[..32]])
    }

    async fn parts(&self, id: &str, rel: &str) -> ApiResult<Vec<Part>> {
        let mut parts: Vec<Part> = self
            .list(&self.parts_prefix(id, rel))
            .await?
            .into_iter()
            .filter_map(|m| {
                let start = m.location.filename()?.parse().ok()?;
                Some(Part {
                    start,
                    size: m.size,
                    key: m.location,
                })
            })
            .collect();
        parts.sort_by_key(|p| (p.start, std::cmp::Reverse(p.size)));
        Ok(parts)
    }

    /// Every object under `prefix`.
    async fn list(&self, prefix: &Key) -> ApiResult<Vec<object_store::ObjectMeta>> {
        self.store
            .list(Some(prefix))
            .try_collect()
            .await
            .map_err(store_error)
    }

    /// Bytes of `rel` received from byte 0 on without a gap (where an upload resumes).
    pub async fn received(&self, id: &str, rel: &str) -> ApiResult<u64> {
        Ok(contiguous(&self.parts(id, rel).await?))
    }

    /// Streams `incoming` towards `key`. The object is not there until the returned
    /// [`Pending`] is committed.
    pub async fn stream_to(
        &self,
        key: Key,
        incoming: Incoming<'_>,
    ) -> (Pending, u64, Result<(), StreamError>) {
        let Incoming {
            body,
            mut skip,
            limit,
            mut hasher,
            counter,
        } = incoming;
        let mut writer =
            BufWriter::with_capacity(self.store.clone(), key, PART_BYTES).with_max_concurrency(2);
        let mut written = 0u64;
        let mut result = Ok(());
        let mut stream = body.into_data_stream();
        while let Some(chunk) = stream.next().await {
            let mut chunk = match chunk {
                Ok(c) => c,
                Err(e) => {
                    result = Err(StreamError::Body(e.to_string()));
                    break;
                }
            };
            if skip > 0 {
                let n = skip.min(chunk.len() as u64) as usize;
                let _ = chunk.split_to(n);
                skip -= n as u64;
            }
            if chunk.is_empty() {
                continue;
            }
            if written + chunk.len() as u64 > limit {
                result = Err(StreamError::TooLarge);
                break;
            }
            if let Some(h) = hasher.as_deref_mut() {
                h.update(&chunk);
            }
            let n = chunk.len() as u64;
            if let Err(e) = writer.put(chunk).await {
                result = Err(StreamError::Io(std::io::Error::other(e)));
                break;
            }
            written += n;
            counter.fetch_add(n, Ordering::Relaxed);
        }
        (Pending { writer }, written, result)
    }

    /// Streams a client's bytes of `rel` from offset `have` into a new part, keeping what
    /// arrived when the body breaks off (the client resumes from there). Returns the bytes
    /// kept.
    pub async fn append_part(
        &self,
        id: &str,
        rel: &str,
        have: u64,
        incoming: Incoming<'_>,
    ) -> (u64, Result<(), StreamError>) {
        let key = self.parts_prefix(id, rel).join(format!("{have:020}"));
        let (pending, written, result) = self.stream_to(key, incoming).await;
        let keep = written > 0 && matches!(result, Ok(()) | Err(StreamError::Body(_)));
        if !keep {
            pending.abort().await;
            return (0, result);
        }
        match pending.commit().await {
            Ok(()) => (written, result),
            Err(e) => (0, Err(StreamError::Io(e))),
        }
    }

    /// Joins the parts of `rel` (all `size` bytes received) into its input object, hashing
    /// them, and removes the parts; returns the SHA-256. `digest`: the hash already computed
    /// when one part holds the whole file (then the store copies it, no bytes pass here).
    pub async fn assemble(
        &self,
        id: &str,
        rel: &str,
        size: u64,
        digest: Option<String>,
    ) -> ApiResult<String> {
        let parts = self.parts(id, rel).await?;
        if contiguous(&parts) < size {
            return Err(ApiError::conflict(
                "offset_mismatch",
                format!("{rel}: parts of the upload went missing; resume from Upload-Offset"),
            ));
        }
        let target = self.input_key(id, rel);
        let copied = match (&digest, parts.as_slice()) {
            (Some(_), [only]) if only.start == 0 && only.size == size => {
                self.store.copy(&only.key, &target).await.is_ok()
            }
            _ => false,
        };
        let digest = match digest.filter(|_| copied) {
            Some(d) => d,
            None => self.join_parts(&parts, size, target).await?,
        };
        self.remove_parts(&parts).await;
        Ok(digest)
    }

    async fn join_parts(&self, parts: &[Part], size: u64, target: Key) -> ApiResult<String> {
        let mut writer = BufWriter::with_capacity(self.store.clone(), target, PART_BYTES)
            .with_max_concurrency(2);
        let mut hasher = Sha256Hasher::new();
        let mut at = 0u64;
        let outcome: ApiResult<()> = async {
            for part in parts {
                if at >= size {
                    break;
                }
                if part.start + part.size <= at {
                    continue; // covered by an earlier, longer part
                }
                let from = at - part.start;
                let got = self
                    .store
                    .get_opts(
                        &part.key,
                        GetOptions {
                            range: Some(GetRange::Offset(from)),
                            ..Default::default()
                        },
                    )
                    .await
                    .map_err(store_error)?;
                let mut stream = got.into_stream();
                while let Some(chunk) = stream.next().await {
                    let mut chunk = chunk.map_err(store_error)?;
                    chunk.truncate((size - at).min(chunk.len() as u64) as usize);
                    hasher.update(&chunk);
                    at += chunk.len() as u64;
                    writer.put(chunk).await.map_err(store_error)?;
                }
            }
            if at != size {
                return Err(ApiError::conflict(
                    "offset_mismatch",
                    "parts of the upload changed while they were joined; resume from Upload-Offset",
                ));
            }
            Ok(())
        }
        .await;
        match outcome {
            Ok(()) => {
                writer.shutdown().await?;
                Ok(hasher.finish_hex())
            }
            Err(e) => {
                let _ = writer.abort().await;
                Err(e)
            }
        }
    }

    async fn remove_parts(&self, parts: &[Part]) {
        for p in parts {
            if let Err(e) = self.store.delete(&p.key).await {
                tracing::warn!(key = %p.key, "upload part not removed: {e}");
            }
        }
    }

    /// Forgets what was received of `rel` (a refused upload leaves nothing behind).
    pub async fn discard_upload(&self, id: &str, rel: &str) -> ApiResult<()> {
        let parts = self.parts(id, rel).await?;
        self.remove_parts(&parts).await;
        match self.store.delete(&self.input_key(id, rel)).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(store_error(e)),
        }
    }

    /// Removes every object of a job (after its row is gone); none is fine.
    pub async fn remove_job(&self, id: &str) -> ApiResult<()> {
        let prefix = self.key(&["jobs", id]);
        let keys = self
            .store
            .list(Some(&prefix))
            .map_ok(|m| m.location)
            .boxed();
        let mut deleted = self.store.delete_stream(keys);
        while let Some(r) = deleted.next().await {
            match r {
                Ok(_) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(store_error(e)),
            }
        }
        Ok(())
    }

    /// The keys of a job's objects, relative to `jobs/{id}/` (`input/…`, `uploads/…`,
    /// `artifacts/…`).
    pub async fn job_keys(&self, id: &str) -> ApiResult<Vec<String>> {
        let prefix = self.key(&["jobs", id]);
        let mut keys: Vec<String> = self
            .list(&prefix)
            .await?
            .iter()
            .filter_map(|m| {
                let rest: Vec<_> = m.location.prefix_match(&prefix)?.collect();
                Some(
                    rest.iter()
                        .map(|p| p.as_ref())
                        .collect::<Vec<_>>()
                        .join("/"),
                )
            })
            .collect();
        keys.sort();
        Ok(keys)
    }

    /// Writes `bytes` at `jobs/{id}/{rel}` (tests plant files with it).
    pub async fn put_job_object(&self, id: &str, rel: &str, bytes: Vec<u8>) -> ApiResult<()> {
        self.store
            .put(&self.key(&["jobs", id, rel]), bytes.into())
            .await
            .map_err(store_error)?;
        Ok(())
    }

    /// The bytes at `jobs/{id}/{rel}`, whole (tests read what was stored with it).
    pub async fn read_job_object(&self, id: &str, rel: &str) -> ApiResult<Vec<u8>> {
        let got = self
            .store
            .get(&self.key(&["jobs", id, rel]))
            .await
            .map_err(store_error)?;
        Ok(got.bytes().await.map_err(store_error)?.to_vec())
    }

    /// The ids of the jobs that have objects (start-up removes those of deleted jobs).
    pub async fn job_ids(&self) -> ApiResult<Vec<String>> {
        let listed = self
            .store
            .list_with_delimiter(Some(&self.key(&["jobs"])))
            .await
            .map_err(store_error)?;
        Ok(listed
            .common_prefixes
            .iter()
            .filter_map(|p| p.filename().map(str::to_owned))
            .collect())
    }

    /// Copies a job's input files into `dir` (streamed to disk): the capture's validation
    /// reads a directory.
    pub async fn download_inputs(
        &self,
        id: &str,
        paths: &[String],
        dir: &std::path::Path,
    ) -> ApiResult<()> {
        for rel in paths {
            let target = dir.join(rel);
            if let Some(parent) = target.parent() {
                tokio::fs::create_dir_all(parent).await?;
            }
            let got = self
                .store
                .get(&self.input_key(id, rel))
                .await
                .map_err(store_error)?;
            let mut out = tokio::io::BufWriter::new(tokio::fs::File::create(&target).await?);
            let mut stream = got.into_stream();
            while let Some(chunk) = stream.next().await {
                out.write_all(&chunk.map_err(store_error)?).await?;
            }
            out.flush().await?;
        }
        Ok(())
    }

    /// Serves the object at `key` with single-range support, as the data directory's files
    /// are served (`api::client::serve_file`): a multi-range request or a suffix longer than
    /// the object gets the whole object; an unsatisfiable range is a JSON 416 with the size.
    pub async fn serve(&self, key: &Key, headers: &HeaderMap) -> ApiResult<Response> {
        let meta = self.store.head(key).await.map_err(|e| match e {
            object_store::Error::NotFound { .. } => {
                ApiError::internal(format!("{key}: recorded but missing in the object store"))
            }
            e => store_error(e),
        })?;
        let size = meta.size;
        let range = match headers.get(header::RANGE).and_then(|v| v.to_str().ok()) {
            None => None,
            Some(r) => match parse_range(r, size) {
                RangeAsked::Whole => None,
                RangeAsked::Part(r) => Some(r),
                RangeAsked::Unsatisfiable => {
                    let mut res = ApiError::new(
                        StatusCode::RANGE_NOT_SATISFIABLE,
                        "range_not_satisfiable",
                        "the Range lies outside the file (see Content-Range for its size)",
                    )
                    .into_response();
                    res.headers_mut().insert(
                        header::CONTENT_RANGE,
                        HeaderValue::from_str(&format!("bytes */{size}")).expect("ascii"),
                    );
                    return Ok(res);
                }
            },
        };
        let mut res = if size == 0 {
            Response::new(Body::empty())
        } else {
            let got = self
                .store
                .get_opts(
                    key,
                    GetOptions {
                        range: range.clone().map(GetRange::Bounded),
                        ..Default::default()
                    },
                )
                .await
                .map_err(store_error)?;
            let stream = got.into_stream().map_err(std::io::Error::other);
            Response::new(Body::from_stream(stream))
        };
        let h = res.headers_mut();
        let mime = mime_guess::from_path(key.as_ref()).first_or_octet_stream();
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_str(mime.as_ref()).expect("mime"),
        );
        h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
        h.insert(
            header::LAST_MODIFIED,
            HeaderValue::from_str(&httpdate::fmt_http_date(meta.last_modified.into()))
                .expect("date"),
        );
        let length = match &range {
            Some(r) => {
                *res.status_mut() = StatusCode::PARTIAL_CONTENT;
                res.headers_mut().insert(
                    header::CONTENT_RANGE,
                    HeaderValue::from_str(&format!("bytes {}-{}/{size}", r.start, r.end - 1))
                        .expect("ascii"),
                );
                r.end - r.start
            }
            None => size,
        };
        res.headers_mut()
            .insert(header::CONTENT_LENGTH, HeaderValue::from(length));
        Ok(res)
    }
}

/// Bytes covered from 0 on without a gap by `parts` (sorted by start).
fn contiguous(parts: &[Part]) -> u64 {
    let mut end = 0;
    for p in parts {
        if p.start > end {
            break;
        }
        end = end.max(p.start + p.size);
    }
    end
}

#[derive(Debug, PartialEq)]
enum RangeAsked {
    Whole,
    Part(std::ops::Range<u64>),
    Unsatisfiable,
}

/// A `Range` header against an object of `size` bytes (RFC 9110 §14): one range is served;
/// several, a malformed one or a suffix covering it all mean the whole object.
fn parse_range(header: &str, size: u64) -> RangeAsked {
    let Some(spec) = header.trim().strip_prefix("bytes=") else {
        return RangeAsked::Whole;
    };
    if spec.contains(',') {
        return RangeAsked::Whole;
    }
    let Some((a, b)) = spec.trim().split_once('-') else {
        return RangeAsked::Whole;
    };
    let (a, b) = (a.trim(), b.trim());
    if a.is_empty() {
        return match b.parse::<u64>() {
            Ok(0) => RangeAsked::Unsatisfiable,
            Ok(n) if n >= size => RangeAsked::Whole,
            Ok(n) => RangeAsked::Part(size - n..size),
            Err(_) => RangeAsked::Whole,
        };
    }
    let Ok(start) = a.parse::<u64>() else {
        return RangeAsked::Whole;
    };
    let end = match b {
        "" => size,
        b => match b.parse::<u64>() {
            Ok(last) if last >= start => (last + 1).min(size),
            _ => return RangeAsked::Whole,
        },
    };
    if start >= size {
        return RangeAsked::Unsatisfiable;
    }
    RangeAsked::Part(start..end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_follow_rfc_9110() {
        use RangeAsked::*;
        assert_eq!(parse_range("bytes=1000-1999", 100_000), Part(1000..2000));
        assert_eq!(parse_range("bytes=10-", 100), Part(10..100));
        assert_eq!(parse_range("bytes=10-1000", 100), Part(10..100));
        assert_eq!(parse_range("bytes=-30", 100), Part(70..100));
        assert_eq!(parse_range("bytes=-300", 100), Whole);
        assert_eq!(parse_range("bytes=0-9,20-29", 100), Whole);
        assert_eq!(parse_range("bytes=100-", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=-0", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=9-3", 100), Whole);
        assert_eq!(parse_range("items=0-1", 100), Whole);
        assert_eq!(parse_range("bytes=x-1", 100), Whole);
    }

    #[test]
    fn received_stops_at_the_first_gap() {
        let part = |start, size| Part {
            start,
            size,
            key: Key::from("p"),
        };
        assert_eq!(contiguous(&[]), 0);
        assert_eq!(contiguous(&[part(0, 10), part(10, 5)]), 15);
        // Two replicas took the same offset: the longer part counts.
        assert_eq!(contiguous(&[part(0, 10), part(0, 4), part(10, 5)]), 15);
        assert_eq!(contiguous(&[part(0, 10), part(5, 10)]), 15);
        assert_eq!(contiguous(&[part(0, 10), part(11, 5)]), 10);
        assert_eq!(contiguous(&[part(3, 10)]), 0);
    }
}
