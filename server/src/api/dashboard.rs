//! What the browser dashboard needs beyond the job routes: one event stream for every job
//! (a page of jobs cannot hold a stream per job: browsers allow six connections per host),
//! the list of workers, and the dashboard's own files (server/ui/, embedded in the binary)
//! served with a strict Content-Security-Policy.

use std::convert::Infallible;
use std::time::Duration;

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use comvs_core::wire::api::rfc3339_ms;
use futures_util::Stream;
use serde::Serialize;

use super::AppState;
use super::auth::ClientAuth;
use super::client::load_view;
use super::extract::Path;
use crate::error::{ApiError, ApiResult};
use crate::store;

/// `GET /v1/events`: a `job` event with the full job whenever any job changes, `deleted`
/// (`{"id"}`) when one is gone, and `resync` when this stream fell behind and missed changes
/// (reload what you show).
pub async fn events(
    _: ClientAuth,
    axum::extract::State(state): axum::extract::State<AppState>,
) -> Sse<impl Stream<Item = Result<SseEvent, Infallible>>> {
    let rx = state.changes.subscribe();
    let stream = futures_util::stream::unfold((state, rx), |(state, mut rx)| async move {
        use tokio::sync::broadcast::error::RecvError;
        let ev = match rx.recv().await {
            Ok(id) => match load_view(&state, &id).await {
                Ok(job) => SseEvent::default()
                    .event("job")
                    .json_data(&job)
                    .expect("job serializes"),
                Err(_) => SseEvent::default()
                    .event("deleted")
                    .json_data(serde_json::json!({ "id": id }))
                    .expect("json"),
            },
            Err(RecvError::Lagged(_)) => SseEvent::default().event("resync").data("{}"),
            Err(RecvError::Closed) => return None,
        };
        Some((Ok(ev), (state, rx)))
    });
    Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}

#[derive(Debug, Serialize)]
pub struct WorkerView {
    pub id: String,
    pub name: String,
    pub version: Option<String>,
    /// The adapter it reported at registration.
    pub gpu: Option<String>,
    pub registered_at: String,
    /// Its last lease request or heartbeat.
    pub last_seen_at: String,
    /// The job it runs now, and that job's stage.
    pub job_id: Option<String>,
    pub stage: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct WorkerList {
    pub workers: Vec<WorkerView>,
}

/// `GET /v1/workers`: registered workers, most recently seen first (at most 500).
pub async fn workers(
    _: ClientAuth,
    axum::extract::State(state): axum::extract::State<AppState>,
) -> ApiResult<axum::Json<WorkerList>> {
    let workers = store::list_workers(&state.pool, 500)
        .await?
        .into_iter()
        .map(|w| WorkerView {
            id: w.id,
            name: w.name,
            version: w.version,
            gpu: w.gpu,
            registered_at: rfc3339_ms(w.registered_at),
            last_seen_at: rfc3339_ms(w.last_seen_at),
            job_id: w.job_id,
            stage: w.stage,
        })
        .collect();
    Ok(axum::Json(WorkerList { workers }))
}

/// The dashboard's files: (name, content type, contents).
const FILES: &[(&str, &str, &str)] = &[
    (
        "index.html",
        "text/html; charset=utf-8",
        include_str!("../../ui/index.html"),
    ),
    (
        "app.css",
        "text/css; charset=utf-8",
        include_str!("../../ui/app.css"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("../../ui/app.js"),
    ),
    (
        "viewer.js",
        "text/javascript; charset=utf-8",
        include_str!("../../ui/viewer.js"),
    ),
    (
        "upload.js",
        "text/javascript; charset=utf-8",
        include_str!("../../ui/upload.js"),
    ),
    (
        "sha256.js",
        "text/javascript; charset=utf-8",
        include_str!("../../ui/sha256.js"),
    ),
];

/// No inline script or style, nothing from elsewhere, no framing: what the pages load is
/// what this binary serves.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
    img-src 'self' data: blob:; connect-src 'self'; base-uri 'none'; form-action 'none'; \
    frame-ancestors 'none'";

fn serve(name: &str) -> Response {
    let Some((_, kind, body)) = FILES.iter().find(|(n, _, _)| *n == name) else {
        return ApiError::not_found(format!("no dashboard file {name:?}")).into_response();
    };
    let mut res = (StatusCode::OK, *body).into_response();
    let h = res.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    // The files change with the binary: revalidate rather than serve a stale script.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    res
}

/// `GET /`: the dashboard (its sign-in page when no token is kept).
pub async fn index() -> Response {
    serve("index.html")
}

/// `GET /ui/{file}`: the dashboard's scripts and styles.
pub async fn asset(Path(file): Path<String>) -> Response {
    serve(&file)
}
