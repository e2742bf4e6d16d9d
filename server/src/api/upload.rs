//! Client uploads of a job's declared files: streamed to disk, resumable (`HEAD` →
//! `Upload-Offset`, `Content-Range`), idempotent, size-limited, checksummed at the last byte.

use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use comvs_core::checksum::Sha256Hasher;
use comvs_core::wire::api::{FileStatus, JobState};

use super::AppState;
use super::auth::ClientAuth;
use super::client::existing_job;
use super::extract::Path;
use super::stream::{StreamError, append_body};
use crate::error::{ApiError, ApiResult};
use crate::files;
use crate::store;

/// How long an upload waits for another request on the same file to end before a 409, and
/// how often it looks.
const UPLOAD_WAIT_MS: u64 = 3000;
const UPLOAD_POLL_MS: u64 = 25;

pub async fn list_files(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<Vec<FileStatus>>> {
    existing_job(&state, &id).await?;
    let mut out = Vec::new();
    for f in store::files(&state.pool, &id).await? {
        let received = if f.complete {
            f.size
        } else {
            received(&state, &id, &f.path).await?
        };
        out.push(FileStatus {
            path: f.path,
            size: f.size,
            sha256: f.sha256,
            received,
            complete: f.complete,
        });
    }
    Ok(axum::Json(out))
}

async fn on_disk_len(path: &std::path::Path) -> u64 {
    tokio::fs::metadata(path).await.map_or(0, |m| m.len())
}

/// Bytes of an incomplete upload the server holds, wherever they are.
async fn received(state: &AppState, id: &str, path: &str) -> ApiResult<u64> {
    match &state.objects {
        Some(objects) => objects.received(id, path).await,
        None => Ok(on_disk_len(&files::input_dir(&state.config.jobs_dir(), id).join(path)).await),
    }
}

async fn declared_file(
    state: &AppState,
    id: &str,
    path: &str,
) -> ApiResult<(store::JobRow, store::FileRow)> {
    let job = existing_job(state, id).await?;
    files::check_relative_path(path)?;
    let file = store::file(&state.pool, id, path)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("job {id} declares no file {path:?}")))?;
    Ok((job, file))
}

fn upload_headers(res: &mut Response, received: u64, size: u64, complete: bool) {
    let h = res.headers_mut();
    h.insert("upload-offset", HeaderValue::from(received));
    h.insert("upload-length", HeaderValue::from(size));
    h.insert(
        "upload-complete",
        HeaderValue::from_static(if complete { "true" } else { "false" }),
    );
}

/// `HEAD /v1/jobs/{id}/files/{path}`: where to resume (`Upload-Offset`).
pub async fn file_status(
    _: ClientAuth,
    State(state): State<AppState>,
    Path((id, path)): Path<(String, String)>,
) -> ApiResult<Response> {
    let (_, file) = declared_file(&state, &id, &path).await?;
    let received = if file.complete {
        file.size
    } else {
        received(&state, &id, &path).await?
    };
    let mut res = StatusCode::OK.into_response();
    upload_headers(&mut res, received, file.size, file.complete);
    Ok(res)
}

/// The request's `Content-Range` ([`parse_content_range`]); None without one.
fn content_range(headers: &HeaderMap) -> ApiResult<Option<(u64, u64)>> {
    let Some(v) = headers.get(header::CONTENT_RANGE) else {
        return Ok(None);
    };
    v.to_str()
        .ok()
        .and_then(parse_content_range)
        .map(Some)
        .ok_or_else(|| {
            ApiError::bad_request(
                "bad_request",
                "Content-Range: expected 'bytes START-END/TOTAL'",
            )
        })
}

/// `bytes START-END/TOTAL` → (START, TOTAL), with START ≤ END < TOTAL; `bytes */TOTAL` →
/// (TOTAL, TOTAL) (no bytes in this body: the upload is at its end). None when malformed.
pub fn parse_content_range(s: &str) -> Option<(u64, u64)> {
    let rest = s.strip_prefix("bytes ")?;
    let (range, total) = rest.split_once('/')?;
    let total: u64 = total.parse().ok()?;
    if range == "*" {
        return Some((total, total));
    }
    let (start, end) = range.split_once('-')?;
    let start: u64 = start.parse().ok()?;
    let end: u64 = end.parse().ok()?;
    if end < start || end >= total {
        return None;
    }
    Some((start, total))
}

/// Removes the (job, path) upload marker when the request ends, however it ends.
struct UploadGuard<'a> {
    state: &'a AppState,
    key: (String, String),
}

impl Drop for UploadGuard<'_> {
    fn drop(&mut self) {
        self.state
            .uploads_in_progress
            .lock()
            .expect("upload set")
            .remove(&self.key);
    }
}

/// `PUT /v1/jobs/{id}/files/{path}`: streams (part of) a declared file to disk. Without
/// `Content-Range` the body is the whole file; bytes already on disk are skipped, so a
/// re-sent file is completed, not duplicated. When the last byte arrives the SHA-256 is
/// checked against the declared one.
pub async fn upload_file(
    _: ClientAuth,
    State(state): State<AppState>,
    Path((id, path)): Path<(String, String)>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    let (job, file) = declared_file(&state, &id, &path).await?;
    let done = |received: u64, complete: bool| {
        let status = FileStatus {
            path: file.path.clone(),
            size: file.size,
            sha256: file.sha256.clone(),
            received,
            complete,
        };
        let mut res = (StatusCode::OK, axum::Json(status)).into_response();
        upload_headers(&mut res, received, file.size, complete);
        res
    };
    if file.complete {
        return Ok(done(file.size, true));
    }
    if job.state != JobState::Uploading {
        return Err(ApiError::conflict(
            "invalid_transition",
            format!(
                "job {id} is {}: files can be uploaded only while uploading",
                job.state
            ),
        ));
    }
    let (start, total) = content_range(&headers)?.unwrap_or((0, file.size));
    if total != file.size {
        return Err(ApiError::bad_request(
            "size_mismatch",
            format!(
                "{path}: Content-Range total {total} ≠ declared size {}",
                file.size
            ),
        ));
    }
    let key = (id.clone(), path.clone());
    // A request cut off a moment ago may still be finishing (its connection's end not yet
    // seen, or syncing what it got): give it a little time before refusing. Answering at
    // once would close this connection while the client is still sending its body, which
    // most clients see as a broken pipe rather than as the 409.
    let mut waited = 0;
    while !state
        .uploads_in_progress
        .lock()
        .expect("upload set")
        .insert(key.clone())
    {
        if waited >= UPLOAD_WAIT_MS {
            return Err(ApiError::conflict(
                "upload_in_progress",
                format!("{path} is being uploaded by another request"),
            ));
        }
        tokio::time::sleep(std::time::Duration::from_millis(UPLOAD_POLL_MS)).await;
        waited += UPLOAD_POLL_MS;
    }
    let _guard = UploadGuard { state: &state, key };

    let (received, complete) = match &state.objects {
        Some(objects) => {
            upload_object(&state, objects, &id, &path, &file, start, &headers, body).await?
        }
        None => upload_local(&state, &id, &path, &file, start, &headers, body).await?,
    };
    Ok(done(received, complete))
}

/// The upload into the data directory: appended to the file, which holds what was received.
async fn upload_local(
    state: &AppState,
    id: &str,
    path: &str,
    file: &store::FileRow,
    start: u64,
    headers: &HeaderMap,
    body: Body,
) -> ApiResult<(u64, bool)> {
    let jobs = state.config.jobs_dir();
    let target = files::inside(&jobs, &files::input_dir(&jobs, id), path).await?;
    if let Some(parent) = target.parent() {
        tokio::fs::create_dir_all(parent).await?;
    }
    let have = on_disk_len(&target).await;
    if start > have {
        return Err(offset_mismatch(path, start, have));
    }
    check_length(headers, start, file.size, path)?;
    let handle = tokio::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&target)
        .await?;
    // Hash on the way when the whole file streams in this request; else re-read at the end.
    let mut hasher = (have == 0).then(Sha256Hasher::new);
    let (written, result) = append_body(
        body,
        handle,
        have - start,
        file.size - have,
        hasher.as_mut(),
        super::metrics::Metrics::bytes(&state.metrics.upload_bytes),
    )
    .await;
    let received = have + written;
    match result {
        Ok(()) => {}
        Err(StreamError::TooLarge) => {
            truncate(&target, have).await?;
            return Err(body_too_large(state, id, path, have, file.size).await);
        }
        Err(StreamError::Body(e)) => {
            return Err(interrupted(state, id, path, received, e).await);
        }
        Err(StreamError::Io(e)) => {
            // Keep what was written when the store can still record it, so the client
            // resumes from there once space is freed; else roll the file back to what the
            // store says. Shrinking a file needs no space, and on a full disk giving back the
            // last MiB leaves SQLite the room to record the rest.
            // `received` counts bytes handed to the write buffer; the file holds what
            // really reached the disk.
            let on_disk = tokio::fs::metadata(&target)
                .await
                .map_or(have, |m| m.len())
                .min(received);
            let keep = if crate::error::disk_is_full(&e) {
                have.max(on_disk.saturating_sub(1 << 20))
            } else {
                on_disk
            };
            let _ = truncate(&target, keep).await;
            let kept = match store::set_file_received(&state.pool, id, path, keep, false).await {
                Ok(()) => keep,
                Err(_) => {
                    let _ = truncate(&target, have).await;
                    have
                }
            };
            state.changed(id, false);
            tracing::warn!(job = %id, %path, kept, "upload stopped: {e}");
            return Err(e.into());
        }
    }
    if received < file.size {
        store::set_file_received(&state.pool, id, path, received, false).await?;
        state.changed(id, false);
        return Ok((received, false));
    }
    let digest = match hasher {
        Some(h) => h.finish_hex(),
        None => {
            let t = target.clone();
            tokio::task::spawn_blocking(move || comvs_core::checksum::sha256_file(&t))
                .await
                .map_err(|e| ApiError::internal(e.to_string()))??
        }
    };
    if digest != file.sha256 {
        truncate(&target, 0).await?;
        store::set_file_received(&state.pool, id, path, 0, false).await?;
        return Err(checksum_mismatch(path, &digest, &file.sha256));
    }
    store::set_file_received(&state.pool, id, path, received, true).await?;
    state.changed(id, false);
    Ok((received, true))
}

/// The upload into the object store: each request's bytes one part ([`crate::objects`]), so
/// an upload may go on through another replica.
#[allow(clippy::too_many_arguments)]
async fn upload_object(
    state: &AppState,
    objects: &crate::objects::Objects,
    id: &str,
    path: &str,
    file: &store::FileRow,
    start: u64,
    headers: &HeaderMap,
    body: Body,
) -> ApiResult<(u64, bool)> {
    let have = objects.received(id, path).await?;
    if start > have {
        return Err(offset_mismatch(path, start, have));
    }
    check_length(headers, start, file.size, path)?;
    // Hashed on the way when the whole file streams in this request; else joined and hashed.
    let mut hasher = (have == 0).then(Sha256Hasher::new);
    let incoming = crate::objects::Incoming {
        body,
        skip: have - start,
        limit: file.size - have,
        hasher: hasher.as_mut(),
        counter: super::metrics::Metrics::bytes(&state.metrics.upload_bytes),
    };
    let (written, result) = objects.append_part(id, path, have, incoming).await;
    let received = have + written;
    match result {
        Ok(()) => {}
        Err(StreamError::TooLarge) => {
            return Err(body_too_large(state, id, path, have, file.size).await);
        }
        Err(StreamError::Body(e)) => {
            return Err(interrupted(state, id, path, received, e).await);
        }
        Err(StreamError::Io(e)) => {
            tracing::warn!(job = %id, %path, have, "upload stopped: {e}");
            return Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "object_store_unavailable",
                format!(
                    "{path}: the object store refused the upload ({e}); resume from Upload-Offset"
                ),
            ));
        }
    }
    if received < file.size {
        store::set_file_received(&state.pool, id, path, received, false).await?;
        state.changed(id, false);
        return Ok((received, false));
    }
    let whole = hasher.map(|h| h.finish_hex());
    let digest = objects.assemble(id, path, file.size, whole).await?;
    if digest != file.sha256 {
        objects.discard_upload(id, path).await?;
        store::set_file_received(&state.pool, id, path, 0, false).await?;
        return Err(checksum_mismatch(path, &digest, &file.sha256));
    }
    store::set_file_received(&state.pool, id, path, received, true).await?;
    state.changed(id, false);
    Ok((received, true))
}

/// 413 for a body holding more than the declared size; the server keeps the `have` bytes it
/// had before this request.
async fn body_too_large(state: &AppState, id: &str, path: &str, have: u64, size: u64) -> ApiError {
    if let Err(e) = store::set_file_received(&state.pool, id, path, have, false).await {
        return e.into();
    }
    ApiError::too_large(format!(
        "{path}: the body holds more than the declared {size} bytes"
    ))
}

/// The body broke off: what arrived (`received` bytes in all) is kept and recorded, so the
/// client resumes from there.
async fn interrupted(state: &AppState, id: &str, path: &str, received: u64, e: String) -> ApiError {
    if let Err(e) = store::set_file_received(&state.pool, id, path, received, false).await {
        return e.into();
    }
    state.changed(id, false);
    tracing::info!(job = %id, %path, received, "upload interrupted: {e}");
    ApiError::bad_request("upload_interrupted", e)
}

/// 413 when the request's `Content-Length` from `start` goes beyond the declared size.
fn check_length(headers: &HeaderMap, start: u64, size: u64, path: &str) -> ApiResult<()> {
    if let Some(len) = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        // Checked: a Content-Length near u64::MAX must not wrap past the limit.
        && start.checked_add(len).is_none_or(|end| end > size)
    {
        return Err(ApiError::too_large(format!(
            "{path}: {len} bytes from offset {start} exceed the declared size {size}"
        )));
    }
    Ok(())
}

fn offset_mismatch(path: &str, start: u64, have: u64) -> ApiError {
    ApiError::conflict(
        "offset_mismatch",
        format!(
            "{path}: upload starts at byte {start} but the server has {have}; resume from Upload-Offset"
        ),
    )
}

fn checksum_mismatch(path: &str, digest: &str, declared: &str) -> ApiError {
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "checksum_mismatch",
        format!(
            "{path}: SHA-256 of the received bytes is {digest}, declared {declared}; the file was discarded, upload it again"
        ),
    )
}

/// Cuts a partly uploaded file back to `len` bytes; at 0 the file goes, so a refused upload
/// leaves nothing behind.
async fn truncate(path: &std::path::Path, len: u64) -> std::io::Result<()> {
    if len == 0 {
        return match tokio::fs::remove_file(path).await {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        };
    }
    let f = tokio::fs::OpenOptions::new().write(true).open(path).await?;
    f.set_len(len).await?;
    f.sync_data().await
}
