//! Client routes: create a job, upload its capture (streamed, resumable), commit, follow,
//! cancel, retry, delete, download outputs.

use std::collections::HashSet;
use std::convert::Infallible;
use std::time::Duration;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use comvs_core::checksum::is_sha256_hex;
use comvs_core::wire::api::{
    Artifact, CreateJob, ErrorDetail, Job, JobList, JobState, Problem, UploadSummary, rfc3339_ms,
};
use futures_util::Stream;
use serde::Deserialize;

use super::AppState;
use super::auth::ClientAuth;
use super::extract::{Json, Path, Query};
use crate::error::{ApiError, ApiResult};
use crate::files;
use crate::lifecycle::Event;
use crate::store::{self, Changes, JobDetail, TransitionError};

pub fn job_view(detail: &JobDetail) -> Job {
    let j = &detail.row;
    Job {
        id: j.id.clone(),
        name: j.name.clone(),
        state: j.state,
        stage: j.stage.clone(),
        progress: if j.state == JobState::Succeeded {
            1.0
        } else {
            j.progress
        },
        message: j.message.clone(),
        attempt: j.attempt,
        max_attempts: j.max_attempts,
        queue_position: detail.queue_position,
        checkpoint: j.checkpoint_stage.clone(),
        error: j.error_code.as_ref().map(|code| ErrorDetail {
            code: code.clone(),
            message: j.error_message.clone().unwrap_or_default(),
            problems: None,
        }),
        options: j.options.clone(),
        upload: UploadSummary {
            files: detail.files,
            files_complete: detail.files_complete,
            bytes: detail.bytes,
            bytes_received: detail.bytes_received,
        },
        outputs: detail
            .outputs
            .iter()
            .map(|a| Artifact {
                url: format!("/v1/jobs/{}/artifacts/{}", j.id, a.path),
                path: a.path.clone(),
                size: a.size,
                sha256: a.sha256.clone(),
            })
            .collect(),
        metrics: j.metrics.clone(),
        created_at: rfc3339_ms(j.created_at),
        updated_at: rfc3339_ms(j.updated_at),
        started_at: j.started_at.map(rfc3339_ms),
        finished_at: j.finished_at.map(rfc3339_ms),
    }
}

pub async fn load_view(state: &AppState, id: &str) -> ApiResult<Job> {
    let detail = store::job_detail(&state.pool, id)
        .await?
        .ok_or_else(|| ApiError::job_not_found(id))?;
    Ok(job_view(&detail))
}

/// The job's row, or 404.
pub async fn existing_job(state: &AppState, id: &str) -> ApiResult<store::JobRow> {
    store::job(&state.pool, id)
        .await?
        .ok_or_else(|| ApiError::job_not_found(id))
}

pub fn transition_error(id: &str, e: TransitionError) -> ApiError {
    match e {
        TransitionError::NotFound => ApiError::job_not_found(id),
        TransitionError::Invalid(t) => ApiError::conflict("invalid_transition", t.to_string()),
        TransitionError::Db(e) => e.into(),
    }
}

fn check_create(state: &AppState, req: &CreateJob) -> ApiResult<()> {
    let cfg = &state.config;
    if req.files.is_empty() {
        return Err(ApiError::bad_request(
            "bad_request",
            "files: a job needs the list of its capture files",
        ));
    }
    if req.files.len() > cfg.max_files {
        return Err(ApiError::too_large(format!(
            "files: {} files declared, at most {} per job",
            req.files.len(),
            cfg.max_files
        )));
    }
    let mut seen = HashSet::new();
    for (i, f) in req.files.iter().enumerate() {
        files::check_relative_path(&f.path)?;
        if !seen.insert(f.path.as_str()) {
            return Err(ApiError::bad_request(
                "bad_request",
                format!("files[{i}].path: {:?} is declared twice", f.path),
            ));
        }
        if !is_sha256_hex(&f.sha256) {
            return Err(ApiError::bad_request(
                "bad_request",
                format!("files[{i}].sha256: not a lower-case hex SHA-256"),
            ));
        }
        if f.size > cfg.max_file_size {
            return Err(ApiError::too_large(format!(
                "files[{i}] {:?}: {} bytes, the limit is {} bytes",
                f.path, f.size, cfg.max_file_size
            )));
        }
    }
    // A file and a folder of the same name cannot both exist on disk.
    for (i, f) in req.files.iter().enumerate() {
        let mut prefix = f.path.as_str();
        while let Some((parent, _)) = prefix.rsplit_once('/') {
            if seen.contains(parent) {
                return Err(ApiError::bad_request(
                    "bad_path",
                    format!(
                        "files[{i}].path: {:?} is inside {parent:?}, which is declared as a file",
                        f.path
                    ),
                ));
            }
            prefix = parent;
        }
    }
    for key in req.options.keys() {
        if key.is_empty() || key.contains('=') || key.chars().any(char::is_whitespace) {
            return Err(ApiError::bad_request(
                "bad_request",
                format!("options: bad option name {key:?}"),
            ));
        }
    }
    // The same rules the CLI, `comvs submit` and the worker apply: a bad option is refused
    // now, not after the job has waited for a worker.
    comvs_core::options::PipelineOptions::from_job_options(&req.options).map_err(|e| {
        ApiError::bad_request(
            "invalid_option",
            format!("options.{}: {}", e.key, e.message),
        )
    })?;
    if let Some(m) = req.max_attempts
        && (m == 0 || m > cfg.max_attempts)
    {
        return Err(ApiError::bad_request(
            "bad_request",
            format!("max_attempts: must be 1..={}", cfg.max_attempts),
        ));
    }
    Ok(())
}

/// `POST /v1/jobs`: 201 with the new job, or 200 with the job an `Idempotency-Key` already
/// created (409 when that key was used for a different request).
pub async fn create_job(
    _: ClientAuth,
    State(state): State<AppState>,
    headers: HeaderMap,
    Json(req): Json<CreateJob>,
) -> ApiResult<Response> {
    check_create(&state, &req)?;
    let key = match headers.get("idempotency-key") {
        Some(v) => Some(
            v.to_str()
                .ok()
                .filter(|k| !k.is_empty() && k.len() <= 256)
                .ok_or_else(|| {
                    ApiError::bad_request("bad_request", "Idempotency-Key: 1–256 visible ASCII")
                })?
                .to_owned(),
        ),
        None => None,
    };
    let request_hash =
        comvs_core::checksum::sha256_hex(serde_json::to_string(&req).expect("json").as_bytes());
    if let Some(k) = &key
        && let Some(existing) = store::job_by_idempotency_key(&state.pool, k).await?
    {
        return replay(&state, existing, &request_hash).await;
    }
    let _quota = match state.config.max_disk_bytes {
        Some(limit) => Some(check_quota(&state, &req, limit).await?),
        None => None,
    };
    let id = super::random_id("", 16);
    let new = store::NewJob {
        id: &id,
        name: req.name.as_deref(),
        options: &req.options,
        files: &req.files,
        max_attempts: req.max_attempts.unwrap_or(state.config.max_attempts),
        idempotency_key: key.as_deref(),
        request_hash: &request_hash,
    };
    if let Err(e) = store::insert_job(&state.pool, &new).await {
        // Two requests with one key raced: the other one won.
        if let Some(k) = &key
            && let Some(existing) = store::job_by_idempotency_key(&state.pool, k).await?
        {
            return replay(&state, existing, &request_hash).await;
        }
        return Err(e.into());
    }
    if state.objects.is_none() {
        tokio::fs::create_dir_all(files::input_dir(&state.config.jobs_dir(), &id)).await?;
    }
    state.metrics.jobs_created.inc();
    tracing::info!(job = %id, files = req.files.len(), "job created");
    state.changed(&id, false);
    let view = load_view(&state, &id).await?;
    let mut res = (StatusCode::CREATED, axum::Json(view)).into_response();
    res.headers_mut().insert(
        header::LOCATION,
        HeaderValue::from_str(&format!("/v1/jobs/{id}")).expect("ascii id"),
    );
    Ok(res)
}

/// Held until an admitted job is inserted: this process's lock and, with replicas on
/// PostgreSQL, the lock they share ([`store::quota_lock`]).
struct QuotaGuard<'a> {
    _here: tokio::sync::MutexGuard<'a, ()>,
    _shared: Option<sqlx::Transaction<'static, sqlx::Any>>,
}

/// Refuses (507) a job whose declared files do not fit into the data directory's quota; the
/// returned guard is held until the job is inserted.
async fn check_quota<'a>(
    state: &'a AppState,
    req: &CreateJob,
    limit: u64,
) -> ApiResult<QuotaGuard<'a>> {
    let guard = QuotaGuard {
        _here: state.quota.lock().await,
        _shared: store::quota_lock(&state.pool).await?,
    };
    let database = match state.config.sqlite_path() {
        Some(db) => crate::files::database_bytes(&db).await,
        None => 0, // PostgreSQL keeps the job store elsewhere
    };
    let used = store::bytes_reserved(&state.pool).await? + database;
    let wanted: u64 = req.files.iter().map(|f| f.size).sum();
    if used.saturating_add(wanted) > limit {
        return Err(ApiError::new(
            StatusCode::INSUFFICIENT_STORAGE,
            "insufficient_storage",
            format!(
                "the job's files ({}) do not fit: the data directory's quota (--max-disk-gb {}) \
                 has {} of {} in use; delete finished jobs to free space",
                gb(wanted),
                limit as f64 / 1e9,
                gb(used),
                gb(limit)
            ),
        ));
    }
    Ok(guard)
}

fn gb(bytes: u64) -> String {
    format!("{:.3} GB", bytes as f64 / 1e9)
}

async fn replay(state: &AppState, existing: store::JobRow, hash: &str) -> ApiResult<Response> {
    if existing.request_hash != hash {
        return Err(ApiError::conflict(
            "idempotency_conflict",
            format!(
                "Idempotency-Key was already used for job {} with a different request",
                existing.id
            ),
        ));
    }
    let view = load_view(state, &existing.id).await?;
    Ok((StatusCode::OK, axum::Json(view)).into_response())
}

/// How long a cached job view may be served even without a change notification (upload
/// byte counts of files still arriving are not notified).
const VIEW_TTL: Duration = Duration::from_secs(1);

pub async fn get_job(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    use std::sync::atomic::Ordering;
    let json_response = |json: axum::body::Bytes| {
        ([(header::CONTENT_TYPE, "application/json")], json).into_response()
    };
    let generation = state.generation.load(Ordering::SeqCst);
    if let Some(v) = state.views.lock().expect("views").get(&id)
        && v.generation == generation
        && v.at.elapsed() < VIEW_TTL
    {
        return Ok(json_response(v.json.clone()));
    }
    let json =
        axum::body::Bytes::from(serde_json::to_vec(&load_view(&state, &id).await?).expect("json"));
    let mut views = state.views.lock().expect("views");
    if views.len() > 10_000 {
        views.clear();
    }
    views.insert(
        id,
        super::CachedView {
            generation,
            at: std::time::Instant::now(),
            json: json.clone(),
        },
    );
    Ok(json_response(json))
}

#[derive(Deserialize)]
pub struct ListQuery {
    /// Comma-separated states.
    state: Option<String>,
    limit: Option<u32>,
    cursor: Option<String>,
}

pub async fn list_jobs(
    _: ClientAuth,
    State(state): State<AppState>,
    Query(q): Query<ListQuery>,
) -> ApiResult<axum::Json<JobList>> {
    let mut states = Vec::new();
    for s in q
        .state
        .iter()
        .flat_map(|s| s.split(','))
        .filter(|s| !s.is_empty())
    {
        states.push(JobState::parse(s).ok_or_else(|| {
            ApiError::bad_request("bad_request", format!("state: unknown state {s:?}"))
        })?);
    }
    let limit = q.limit.unwrap_or(50);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::bad_request(
            "bad_request",
            "limit: must be 1..=500",
        ));
    }
    let before = match &q.cursor {
        None => None,
        Some(c) => {
            let bad =
                || ApiError::bad_request("bad_request", "cursor: not a cursor from next_cursor");
            let (t, id) = c.split_once('-').ok_or_else(bad)?;
            Some((t.parse::<i64>().map_err(|_| bad())?, id.to_owned()))
        }
    };
    let rows = store::list_jobs(&state.pool, &states, before, limit).await?;
    let next_cursor = (rows.len() == limit as usize)
        .then(|| {
            rows.last()
                .map(|r| format!("{}-{}", r.row.created_at, r.row.id))
        })
        .flatten();
    let jobs = rows.iter().map(job_view).collect();
    Ok(axum::Json(JobList { jobs, next_cursor }))
}

pub async fn delete_job(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    // The row goes first: a crash before the files are gone leaves an orphan directory,
    // which start-up sweeps, never a job whose files are missing. On a full disk the row
    // cannot be deleted (SQLite needs room to write): then the files go first, to make that
    // room — deleting is how a user frees a full disk.
    let deleted = match store::delete_job(&state.pool, &id).await {
        Err(e) if crate::error::store_is_full(&e) => {
            existing_job(&state, &id).await?;
            tracing::warn!(job = %id, "disk full: removing the job's files before its row");
            state.remove_job_files(&id).await?;
            store::delete_job(&state.pool, &id).await?
        }
        r => r?,
    };
    if !deleted {
        return Err(ApiError::job_not_found(&id));
    }
    state.remove_job_files(&id).await?;
    tracing::info!(job = %id, "job deleted");
    state.changed(&id, false);
    Ok(StatusCode::NO_CONTENT)
}

/// `POST /v1/jobs/{id}/commit`: every declared file complete and the capture valid → queued.
pub async fn commit(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<Job>> {
    let job = existing_job(&state, &id).await?;
    crate::lifecycle::next(job.state, Event::Commit)
        .map_err(|e| ApiError::conflict("invalid_transition", e.to_string()))?;
    let declared = store::files(&state.pool, &id).await?;
    let missing: Vec<String> = declared
        .iter()
        .filter(|f| !f.complete)
        .map(|f| f.path.clone())
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(10).map(String::as_str).collect();
        return Err(ApiError::conflict(
            "upload_incomplete",
            format!(
                "{} declared file(s) not fully uploaded: {}{}",
                missing.len(),
                shown.join(", "),
                if missing.len() > shown.len() {
                    ", …"
                } else {
                    ""
                }
            ),
        ));
    }
    // Validation reads a directory: with an object store, a scratch copy of the capture.
    let scratch = match &state.objects {
        Some(objects) => {
            let dir = state
                .config
                .data_dir
                .join("tmp")
                .join(format!("commit-{id}-{}", super::random_id("", 4)));
            let scratch = ScratchDir(dir.clone());
            let paths: Vec<String> = declared.into_iter().map(|f| f.path).collect();
            objects.download_inputs(&id, &paths, &dir).await?;
            Some(scratch)
        }
        None => None,
    };
    let input = match &scratch {
        Some(s) => s.0.clone(),
        None => files::input_dir(&state.config.jobs_dir(), &id),
    };
    let root = input.clone();
    let (link, check) = tokio::task::spawn_blocking(move || {
        // Validation reads the capture's files: never through a planted symbolic link.
        match files::find_symlink(&root) {
            Some(link) => (Some(link), None),
            None => (None, Some(comvs_core::scene::Capture::open(&root))),
        }
    })
    .await
    .map_err(|e| ApiError::internal(e.to_string()))?;
    if let Some(link) = link {
        tracing::warn!(job = %id, path = %link.display(), "refused a capture holding a symbolic link");
        return Err(ApiError::bad_request(
            "bad_path",
            format!(
                "{}: a symbolic link in the uploaded capture; refused",
                link.strip_prefix(&input).unwrap_or(&link).display()
            ),
        ));
    }
    let check = check.expect("validated");
    if let Err(errors) = check {
        let problems: Vec<Problem> = errors
            .reports()
            .into_iter()
            .map(|p| Problem {
                code: p.code.to_owned(),
                file: p
                    .file
                    .strip_prefix(&input)
                    .unwrap_or(&p.file)
                    .to_string_lossy()
                    .into_owned(),
                // Name files relative to the capture, not by the server's paths.
                message: p
                    .message
                    .replace(&format!("{}/", input.display()), "")
                    .replace(&input.display().to_string(), "capture"),
            })
            .collect();
        let mut e = ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_capture",
            format!("the capture has {} problem(s)", problems.len()),
        );
        e.problems = Some(problems);
        return Err(e);
    }
    store::transition(
        &state.pool,
        &id,
        Event::Commit,
        None,
        Changes::default(),
        "committed",
    )
    .await
    .map_err(|e| transition_error(&id, e))?;
    tracing::info!(job = %id, "job committed");
    state.changed(&id, true);
    Ok(axum::Json(load_view(&state, &id).await?))
}

/// A directory removed when dropped, however the request ends.
struct ScratchDir(std::path::PathBuf);

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if let Err(e) = std::fs::remove_dir_all(&self.0)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!(dir = %self.0.display(), "scratch copy not removed: {e}");
        }
    }
}

pub async fn cancel(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<Job>> {
    store::transition(
        &state.pool,
        &id,
        Event::Cancel,
        None,
        Changes::default(),
        "canceled by the client",
    )
    .await
    .map_err(|e| transition_error(&id, e))?;
    state.changed(&id, false);
    Ok(axum::Json(load_view(&state, &id).await?))
}

pub async fn retry(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<Job>> {
    let job = existing_job(&state, &id).await?;
    if job.queued_at.is_none() {
        return Err(ApiError::conflict(
            "invalid_transition",
            "the job was never committed: nothing to retry",
        ));
    }
    // A new round of attempts; the checkpoint stays, so work resumes after it.
    let changes = Changes::default()
        .int("attempt", Some(0))
        .int("not_before", Some(0))
        .text("error_code", None)
        .text("error_message", None)
        .int("finished_at", None);
    store::transition(
        &state.pool,
        &id,
        Event::Retry,
        None,
        changes,
        "retried by the client",
    )
    .await
    .map_err(|e| transition_error(&id, e))?;
    state.changed(&id, true);
    Ok(axum::Json(load_view(&state, &id).await?))
}

/// `GET /v1/jobs/{id}/events`: server-sent events, one `job` event with the full job on
/// every change; the stream ends after a final state.
pub async fn events(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>> {
    let first = load_view(&state, &id).await?;
    let rx = state.changes.subscribe();
    struct S {
        state: AppState,
        id: String,
        rx: tokio::sync::broadcast::Receiver<String>,
        pending: Option<Job>,
        done: bool,
    }
    let init = S {
        state,
        id,
        rx,
        pending: Some(first),
        done: false,
    };
    let stream = futures_util::stream::unfold(init, |mut s| async move {
        loop {
            if s.done {
                return None;
            }
            if let Some(job) = s.pending.take() {
                s.done = job.state.is_terminal();
                let ev = SseEvent::default()
                    .event("job")
                    .json_data(&job)
                    .expect("job serializes");
                return Some((Ok(ev), s));
            }
            match s.rx.recv().await {
                Ok(changed) if changed != s.id => continue,
                Ok(_) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                    match load_view(&s.state, &s.id).await {
                        Ok(job) => s.pending = Some(job),
                        Err(_) => return None, // deleted
                    }
                }
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15))))
}

/// `GET /v1/jobs/{id}/log`: what happened to the job, one line per event.
pub async fn log(
    _: ClientAuth,
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    existing_job(&state, &id).await?;
    let mut text = String::new();
    for (at, msg) in store::job_log(&state.pool, &id).await? {
        text += &format!("{} {msg}\n", rfc3339_ms(at));
    }
    Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], text).into_response())
}

/// `GET /v1/jobs/{id}/artifacts/{path}`: a job's output, with Range support.
pub async fn download(
    _: ClientAuth,
    State(state): State<AppState>,
    Path((id, path)): Path<(String, String)>,
    req: Request,
) -> ApiResult<Response> {
    existing_job(&state, &id).await?;
    serve_artifact(&state, &id, &path, req).await
}

/// Serves an artifact the job's worker uploaded, or 404.
pub async fn serve_artifact(
    state: &AppState,
    job_id: &str,
    path: &str,
    req: Request,
) -> ApiResult<Response> {
    files::check_relative_path(path)?;
    if !store::artifact_exists(&state.pool, job_id, path).await? {
        return Err(ApiError::not_found(format!(
            "job {job_id} has no artifact {path:?}"
        )));
    }
    if let Some(objects) = &state.objects {
        return objects
            .serve(&objects.artifact_key(job_id, path), req.headers())
            .await;
    }
    let jobs = state.config.jobs_dir();
    serve_file(
        files::inside(&jobs, &files::artifacts_dir(&jobs, job_id), path).await?,
        req,
    )
    .await
}

/// Serves a file with Range and conditional-request support. As RFC 9110 §14 allows, a
/// multi-range request is answered with the whole file, and a suffix range longer than the
/// file means the whole file; an unsatisfiable range is a JSON 416 like every other error.
pub async fn serve_file(path: std::path::PathBuf, mut req: Request) -> ApiResult<Response> {
    use tower::ServiceExt;
    if let Some(range) = req
        .headers()
        .get(axum::http::header::RANGE)
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned)
    {
        let size = tokio::fs::metadata(&path).await.map(|m| m.len()).ok();
        let spec = range.trim().strip_prefix("bytes=").unwrap_or("");
        let whole_suffix = spec
            .strip_prefix('-')
            .and_then(|n| n.trim().parse::<u64>().ok())
            .zip(size)
            .is_some_and(|(n, size)| n >= size);
        if spec.contains(',') || whole_suffix {
            req.headers_mut().remove(axum::http::header::RANGE);
        }
    }
    let res = tower_http::services::ServeFile::new(path)
        .oneshot(req)
        .await
        .map_err(|e| ApiError::internal(e.to_string()))?;
    if res.status() == StatusCode::RANGE_NOT_SATISFIABLE {
        let content_range = res
            .headers()
            .get(axum::http::header::CONTENT_RANGE)
            .cloned();
        let mut json = ApiError::new(
            StatusCode::RANGE_NOT_SATISFIABLE,
            "range_not_satisfiable",
            "the Range lies outside the file (see Content-Range for its size)",
        )
        .into_response();
        if let Some(v) = content_range {
            json.headers_mut()
                .insert(axum::http::header::CONTENT_RANGE, v);
        }
        return Ok(json);
    }
    Ok(res.map(Body::new))
}
