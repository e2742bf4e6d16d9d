//! Worker routes: register, lease (long poll), heartbeat (reply carries cancellation), fetch
//! inputs, upload artifacts, checkpoint, complete, fail. Every lease route checks that the
//! lease is still the job's current one (fencing): a worker whose lease expired and was
//! handed to another gets 409 `lease_lost` and must stop.

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use comvs_core::checksum::{Sha256Hasher, is_sha256_hex};
use comvs_core::wire::api::{
    Checkpoint, CheckpointRequest, Complete, Fail, FileSpec, Heartbeat, HeartbeatReply, Job,
    JobState, Lease, RegisterWorker, Worker,
};
use serde::Deserialize;

use super::AppState;
use super::auth::WorkerAuth;
use super::client::{load_view, serve_artifact, serve_file};
use super::extract::{Json, Path, Query};
use super::stream::{StreamError, append_body};
use crate::error::{ApiError, ApiResult};
use crate::files;
use crate::lifecycle::Event;
use crate::store::{self, Changes, JobRow};

pub async fn register(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Json(req): Json<RegisterWorker>,
) -> ApiResult<(StatusCode, axum::Json<Worker>)> {
    if req.name.is_empty() || req.name.len() > 200 {
        return Err(ApiError::bad_request("bad_request", "name: 1–200 bytes"));
    }
    let id = super::random_id("w_", 12);
    store::register_worker(
        &state.pool,
        &id,
        &req.name,
        req.version.as_deref(),
        req.gpu.as_deref(),
        &token,
    )
    .await?;
    tracing::info!(worker = %id, name = %req.name, gpu = ?req.gpu, "worker registered");
    Ok((StatusCode::CREATED, axum::Json(Worker { id })))
}

#[derive(Deserialize)]
pub struct LeaseQuery {
    /// Seconds to wait for a job (long polling); 0 answers at once.
    wait_s: Option<f64>,
}

fn ttl_ms(state: &AppState) -> i64 {
    state.config.lease_ttl.as_millis() as i64
}

/// `POST /v1/workers/{id}/lease`: 200 with a lease, or 204 when no job came within `wait_s`.
pub async fn lease(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path(worker): Path<String>,
    Query(q): Query<LeaseQuery>,
) -> ApiResult<Response> {
    match store::worker_token(&state.pool, &worker).await? {
        None => {
            return Err(ApiError::not_found(format!(
                "no worker {worker:?}: register first"
            )));
        }
        Some(bound) if bound.as_deref() != Some(token.as_str()) => {
            return Err(not_yours(&format!("worker {worker}")));
        }
        Some(_) => {}
    }
    store::touch_worker(&state.pool, &worker).await?;
    let wait_s = q.wait_s.filter(|w| w.is_finite()).unwrap_or(30.0);
    let wait = Duration::from_secs_f64(wait_s.clamp(0.0, 3600.0)).min(state.config.max_lease_wait);
    let deadline = Instant::now() + wait;
    loop {
        // Register interest before looking, so a commit between the two is not missed.
        let notified = state.queue.notified();
        let lease_id = super::random_id("l_", 12);
        if let Some(job) =
            store::claim_next(&state.pool, &lease_id, &worker, ttl_ms(&state)).await?
        {
            state.metrics.leases_granted.inc();
            tracing::info!(job = %job.id, %worker, attempt = job.attempt, "lease granted");
            state.changed(&job.id, false);
            return Ok(axum::Json(lease_body(&state, &job, &lease_id).await?).into_response());
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(StatusCode::NO_CONTENT.into_response());
        }
        // Backoffs end without a notification: look again at least every second.
        let _ = tokio::time::timeout((deadline - now).min(Duration::from_secs(1)), notified).await;
    }
}

async fn lease_body(state: &AppState, job: &JobRow, lease_id: &str) -> ApiResult<Lease> {
    let files = store::files(&state.pool, &job.id)
        .await?
        .into_iter()
        .map(|f| FileSpec {
            path: f.path,
            size: f.size,
            sha256: f.sha256,
        })
        .collect();
    // Partial checkpoints (inside a stage) count even before any stage finished.
    let checkpoint_files: Vec<FileSpec> =
        store::artifacts(&state.pool, &job.id, Some("checkpoint"))
            .await?
            .into_iter()
            .map(|a| FileSpec {
                path: a.path,
                size: a.size,
                sha256: a.sha256,
            })
            .collect();
    let checkpoint =
        (job.checkpoint_stage.is_some() || !checkpoint_files.is_empty()).then(|| Checkpoint {
            stage: job.checkpoint_stage.clone().unwrap_or_default(),
            files: checkpoint_files,
        });
    let ttl = state.config.lease_ttl.as_secs_f64();
    Ok(Lease {
        lease_id: lease_id.to_owned(),
        job_id: job.id.clone(),
        attempt: job.attempt,
        options: job.options.clone(),
        files,
        checkpoint,
        ttl_s: ttl,
        heartbeat_s: ttl / 4.0,
    })
}

fn lease_lost(lease: &str) -> ApiError {
    ApiError::conflict(
        "lease_lost",
        format!("lease {lease} is no longer held (it expired or the job moved on): stop this job"),
    )
}

/// Messages are stored with the job and served on every GET: cut to
/// `MAX_MESSAGE_BYTES` (at a character boundary, marked with "…").
fn bounded(mut m: String) -> String {
    if m.len() > super::MAX_MESSAGE_BYTES {
        let mut end = super::MAX_MESSAGE_BYTES - '…'.len_utf8();
        while !m.is_char_boundary(end) {
            end -= 1;
        }
        m.truncate(end);
        m.push('…');
    }
    m
}

fn not_yours(what: &str) -> ApiError {
    ApiError::new(
        StatusCode::FORBIDDEN,
        "forbidden",
        format!("{what} was registered with another worker token"),
    )
}

/// 403 unless the caller's token registered the worker that holds `lease`. An unknown lease
/// passes here and is answered by the fencing check (409 `lease_lost`).
async fn check_owner(state: &AppState, token: &str, lease: &str) -> ApiResult<()> {
    match store::lease_token(&state.pool, lease).await? {
        Some(bound) if bound.as_deref() != Some(token) => {
            Err(not_yours(&format!("the worker holding lease {lease}")))
        }
        _ => Ok(()),
    }
}

/// The running job that `lease` still holds for the caller's worker, or 403 (another token's
/// lease) or 409 `lease_lost`.
async fn held(state: &AppState, token: &str, lease: &str) -> ApiResult<JobRow> {
    check_owner(state, token, lease).await?;
    match store::job_by_lease(&state.pool, lease).await? {
        Some(j)
            if j.state == JobState::Running
                && j.lease_expires_at.is_some_and(|t| t >= store::now_ms()) =>
        {
            Ok(j)
        }
        _ => Err(lease_lost(lease)),
    }
}

pub async fn heartbeat(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path(lease): Path<String>,
    Json(hb): Json<Heartbeat>,
) -> ApiResult<axum::Json<HeartbeatReply>> {
    check_owner(&state, &token, &lease).await?;
    let mut hb = hb;
    hb.message = hb.message.map(bounded);
    let ttl = state.config.lease_ttl.as_secs_f64();
    if !hb.progress.is_finite() || !(0.0..=1.0).contains(&hb.progress) {
        return Err(ApiError::bad_request(
            "bad_request",
            "progress: must be in 0..=1",
        ));
    }
    let ok = store::heartbeat(
        &state.pool,
        &lease,
        ttl_ms(&state),
        &hb.stage,
        hb.progress,
        hb.message.as_deref(),
    )
    .await?;
    if ok {
        state.changed(
            &store::job_by_lease(&state.pool, &lease)
                .await?
                .map(|j| j.id)
                .unwrap_or_default(),
            false,
        );
        return Ok(axum::Json(HeartbeatReply {
            cancel: false,
            ttl_s: ttl,
        }));
    }
    match store::job_by_lease(&state.pool, &lease).await? {
        Some(j) if j.state == JobState::Canceled => Ok(axum::Json(HeartbeatReply {
            cancel: true,
            ttl_s: ttl,
        })),
        _ => Err(lease_lost(&lease)),
    }
}

pub async fn fetch_input(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path((lease, path)): Path<(String, String)>,
    req: Request,
) -> ApiResult<Response> {
    let job = held(&state, &token, &lease).await?;
    files::check_relative_path(&path)?;
    if store::file(&state.pool, &job.id, &path).await?.is_none() {
        return Err(ApiError::not_found(format!(
            "job {} has no input {path:?}",
            job.id
        )));
    }
    if let Some(objects) = &state.objects {
        return objects
            .serve(&objects.input_key(&job.id, &path), req.headers())
            .await;
    }
    let jobs = state.config.jobs_dir();
    serve_file(
        files::inside(&jobs, &files::input_dir(&jobs, &job.id), &path).await?,
        req,
    )
    .await
}

pub async fn fetch_artifact(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path((lease, path)): Path<(String, String)>,
    req: Request,
) -> ApiResult<Response> {
    let job = held(&state, &token, &lease).await?;
    serve_artifact(&state, &job.id, &path, req).await
}

/// `PUT /v1/leases/{lease}/artifacts/{path}` with `X-Content-Sha256`: streamed to a temporary
/// file, checked, then renamed into place (a half-sent artifact never replaces a good one).
pub async fn upload_artifact(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path((lease, path)): Path<(String, String)>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<StatusCode> {
    // The request's own shape first: a malformed request is a 400 whatever the lease.
    files::check_relative_path(&path)?;
    let declared = headers
        .get("x-content-sha256")
        .and_then(|v| v.to_str().ok())
        .filter(|v| is_sha256_hex(v))
        .ok_or_else(|| {
            ApiError::bad_request(
                "bad_request",
                "X-Content-Sha256: lower-case hex SHA-256 required",
            )
        })?
        .to_owned();
    let job = held(&state, &token, &lease).await?;
    let counter = super::metrics::Metrics::bytes(&state.metrics.artifact_bytes);
    let limit = state.config.max_file_size;
    let mut hasher = Sha256Hasher::new();
    let (staged, written, result) = match &state.objects {
        Some(objects) => {
            let key = objects.artifact_key(&job.id, &path);
            let incoming = crate::objects::Incoming {
                body,
                skip: 0,
                limit,
                hasher: Some(&mut hasher),
                counter,
            };
            let (pending, written, result) = objects.stream_to(key, incoming).await;
            (Staged::Object(pending), written, result)
        }
        None => {
            let jobs = state.config.jobs_dir();
            let target = files::inside(&jobs, &files::artifacts_dir(&jobs, &job.id), &path).await?;
            if let Some(parent) = target.parent() {
                tokio::fs::create_dir_all(parent).await?;
            }
            let mut part_name = target.file_name().unwrap_or_default().to_os_string();
            part_name.push(format!(".part-{lease}"));
            let part = target.with_file_name(part_name);
            let file = tokio::fs::File::create(&part).await?;
            let (written, result) =
                append_body(body, file, 0, limit, Some(&mut hasher), counter).await;
            (Staged::File { part, target }, written, result)
        }
    };
    let checked = match result {
        Ok(()) => {
            let digest = hasher.finish_hex();
            if digest != declared {
                Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "checksum_mismatch",
                    format!("{path}: received SHA-256 {digest}, declared {declared}"),
                ))
            } else if held(&state, &token, &lease).await.is_err() {
                // Fencing again: the lease may have been lost while the body streamed.
                Err(lease_lost(&lease))
            } else {
                Ok(digest)
            }
        }
        Err(StreamError::TooLarge) => Err(ApiError::too_large(format!(
            "{path}: larger than {limit} bytes"
        ))),
        Err(StreamError::Body(e)) => Err(ApiError::bad_request("upload_interrupted", e)),
        Err(StreamError::Io(e)) => Err(e.into()),
    };
    match checked {
        Ok(digest) => {
            staged.publish().await?;
            store::upsert_artifact(&state.pool, &job.id, &path, written, &digest).await?;
            Ok(StatusCode::CREATED)
        }
        Err(e) => {
            staged.discard().await;
            Err(e)
        }
    }
}

/// An artifact received but not yet in place: a half-sent or refused one never replaces a
/// good one.
enum Staged {
    /// `NAME.part-LEASE` beside its target in the data directory, renamed into place.
    File {
        part: std::path::PathBuf,
        target: std::path::PathBuf,
    },
    /// An object upload not yet completed.
    Object(crate::objects::Pending),
}

impl Staged {
    async fn publish(self) -> std::io::Result<()> {
        match self {
            Staged::File { part, target } => tokio::fs::rename(&part, &target).await,
            Staged::Object(pending) => pending.commit().await,
        }
    }

    async fn discard(self) {
        match self {
            Staged::File { part, .. } => {
                let _ = tokio::fs::remove_file(&part).await;
            }
            Staged::Object(pending) => pending.abort().await,
        }
    }
}

pub async fn checkpoint(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path(lease): Path<String>,
    Json(req): Json<CheckpointRequest>,
) -> ApiResult<StatusCode> {
    let job = held(&state, &token, &lease).await?;
    if req.stage.is_empty() {
        return Err(ApiError::bad_request("bad_request", "stage: required"));
    }
    let missing = store::mark_artifacts(&state.pool, &job.id, &req.files, "checkpoint").await?;
    if !missing.is_empty() {
        return Err(ApiError::bad_request(
            "bad_request",
            format!("files: not uploaded: {}", missing.join(", ")),
        ));
    }
    if req.partial {
        store::log_event(
            &state.pool,
            &job.id,
            &format!("checkpoint inside stage {}", req.stage),
        )
        .await?;
        return Ok(StatusCode::NO_CONTENT);
    }
    if !store::set_checkpoint(&state.pool, &lease, &req.stage).await? {
        return Err(lease_lost(&lease));
    }
    store::log_event(
        &state.pool,
        &job.id,
        &format!("checkpoint after stage {}", req.stage),
    )
    .await?;
    state.changed(&job.id, false);
    Ok(StatusCode::NO_CONTENT)
}

pub async fn complete(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path(lease): Path<String>,
    Json(req): Json<Complete>,
) -> ApiResult<axum::Json<Job>> {
    let job = held(&state, &token, &lease).await?;
    let missing = store::mark_artifacts(&state.pool, &job.id, &req.outputs, "output").await?;
    if !missing.is_empty() {
        return Err(ApiError::bad_request(
            "bad_request",
            format!("outputs: not uploaded: {}", missing.join(", ")),
        ));
    }
    let metrics = req.metrics.as_ref().map(|m| m.to_string());
    if let Some(m) = &metrics
        && m.len() > super::MAX_METRICS_BYTES
    {
        return Err(ApiError::too_large(format!(
            "metrics: {} bytes of JSON, at most {}",
            m.len(),
            super::MAX_METRICS_BYTES
        )));
    }
    let changes = Changes::default()
        .text("metrics", metrics)
        .text("stage", Some("done".into()));
    store::transition(
        &state.pool,
        &job.id,
        Event::Complete,
        Some(&lease),
        changes,
        "succeeded",
    )
    .await
    .map_err(|e| match e {
        store::TransitionError::Db(e) => e.into(),
        _ => lease_lost(&lease),
    })?;
    tracing::info!(job = %job.id, "job succeeded");
    // Uploads cut off earlier (a server killed mid-upload, a fenced worker) can no longer be
    // finished: no lease of a finished job takes uploads. Removed here, by whichever replica
    // completes the job, rather than only by a restart of the server that cut them.
    if state.objects.is_none()
        && let Err(e) =
            crate::files::remove_partial_artifacts(&state.config.jobs_dir(), &job.id).await
    {
        tracing::warn!(job = %job.id, "cut-off artifact uploads not removed: {e}");
    }
    state.changed(&job.id, false);
    Ok(axum::Json(load_view(&state, &job.id).await?))
}

pub async fn fail(
    WorkerAuth(token): WorkerAuth,
    State(state): State<AppState>,
    Path(lease): Path<String>,
    Json(req): Json<Fail>,
) -> ApiResult<axum::Json<Job>> {
    let job = held(&state, &token, &lease).await?;
    let mut req = req;
    req.message = bounded(req.message);
    let retry = req.retryable && job.attempt < job.max_attempts;
    let changes = attempt_failed(&state, &job, retry, &req.code, req.message.clone());
    let log = format!(
        "attempt {} failed ({}): {}",
        job.attempt, req.code, req.message
    );
    store::transition(
        &state.pool,
        &job.id,
        Event::Fail { retry },
        Some(&lease),
        changes,
        &log,
    )
    .await
    .map_err(|e| match e {
        store::TransitionError::Db(e) => e.into(),
        _ => lease_lost(&lease),
    })?;
    tracing::warn!(job = %job.id, retry, "{log}");
    state.changed(&job.id, retry);
    Ok(axum::Json(load_view(&state, &job.id).await?))
}

/// The error to record for a failed attempt, and the retry backoff when it will be retried.
fn attempt_failed(
    state: &AppState,
    job: &JobRow,
    retry: bool,
    code: &str,
    message: String,
) -> Changes {
    let changes = Changes::default()
        .text("error_code", Some(code.to_owned()))
        .text("error_message", Some(message));
    if !retry {
        return changes;
    }
    let not_before = store::now_ms() + state.config.backoff(job.attempt).as_millis() as i64;
    changes.int("not_before", Some(not_before))
}

/// Re-queues (or fails, when attempts are used up) every job whose lease expired.
pub async fn expire_leases(state: &AppState) -> Result<(), sqlx::Error> {
    for job in store::expired_leases(&state.pool, store::now_ms()).await? {
        let retry = job.attempt < job.max_attempts;
        let message = format!(
            "attempt {}: the worker stopped sending heartbeats",
            job.attempt
        );
        let changes = attempt_failed(state, &job, retry, "lease_expired", message);
        let lease = job.lease_id.clone().unwrap_or_default();
        match store::transition(
            &state.pool,
            &job.id,
            Event::Expire { retry },
            Some(&lease),
            changes,
            "lease expired",
        )
        .await
        {
            Ok(to) => {
                state.metrics.leases_expired.inc();
                tracing::warn!(job = %job.id, attempt = job.attempt, "lease expired, job {to}");
                state.changed(&job.id, retry);
            }
            Err(store::TransitionError::Db(e)) => return Err(e),
            Err(_) => {} // it moved on meanwhile (heartbeat race, cancel)
        }
    }
    Ok(())
}
