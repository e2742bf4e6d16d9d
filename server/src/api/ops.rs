//! Operations endpoints: liveness, readiness, Prometheus metrics, the OpenAPI document.

use std::fmt::Write as _;
use std::sync::atomic::Ordering;

use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use comvs_core::wire::api::JobState;

use super::AppState;
use crate::error::{ApiError, ApiResult};
use crate::store;

pub const OPENAPI_YAML: &str = include_str!("../../../openapi.yaml");

pub async fn healthz() -> &'static str {
    "ok\n"
}

/// Ready when the job store answers and the data directory takes writes.
pub async fn readyz(State(state): State<AppState>) -> ApiResult<&'static str> {
    sqlx::query("SELECT 1")
        .execute(&state.pool)
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "not_ready",
                format!("job store: {e}"),
            )
        })?;
    let probe = state.config.data_dir.join(".ready-probe");
    tokio::fs::write(&probe, b"ok").await.map_err(|e| {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not_ready",
            format!("data directory: {e}"),
        )
    })?;
    let _ = tokio::fs::remove_file(&probe).await;
    Ok("ready\n")
}

pub async fn metrics(State(state): State<AppState>) -> ApiResult<Response> {
    let c = &state.counters;
    let mut out = String::new();
    let mut counter = |name: &str, help: &str, v: u64| {
        let _ = write!(
            out,
            "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}\n"
        );
    };
    counter(
        "comvs_http_requests_total",
        "HTTP requests received.",
        c.http_requests.load(Ordering::Relaxed),
    );
    counter(
        "comvs_upload_bytes_total",
        "Capture bytes written to disk.",
        c.upload_bytes.load(Ordering::Relaxed),
    );
    counter(
        "comvs_artifact_bytes_total",
        "Artifact bytes uploaded by workers.",
        c.artifact_bytes.load(Ordering::Relaxed),
    );
    counter(
        "comvs_jobs_created_total",
        "Jobs created.",
        c.jobs_created.load(Ordering::Relaxed),
    );
    counter(
        "comvs_leases_granted_total",
        "Leases handed to workers.",
        c.leases_granted.load(Ordering::Relaxed),
    );
    counter(
        "comvs_leases_expired_total",
        "Leases that stopped heartbeating.",
        c.leases_expired.load(Ordering::Relaxed),
    );
    let counts = store::state_counts(&state.pool).await?;
    out += "# HELP comvs_jobs Jobs in the store by state.\n# TYPE comvs_jobs gauge\n";
    for s in JobState::ALL {
        let n = counts
            .iter()
            .find(|(k, _)| k == s.as_str())
            .map_or(0, |(_, n)| *n);
        let _ = writeln!(out, "comvs_jobs{{state=\"{s}\"}} {n}");
    }
    let workers = store::worker_count(&state.pool).await?;
    let _ = write!(
        out,
        "# HELP comvs_workers_registered Workers that ever registered.\n# TYPE comvs_workers_registered gauge\ncomvs_workers_registered {workers}\n"
    );
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}

pub async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/yaml")], OPENAPI_YAML).into_response()
}

pub async fn count_requests(State(state): State<AppState>, req: Request, next: Next) -> Response {
    state.counters.http_requests.fetch_add(1, Ordering::Relaxed);
    next.run(req).await
}
