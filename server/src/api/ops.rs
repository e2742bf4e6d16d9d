//! Operations endpoints: liveness, readiness, Prometheus metrics, the OpenAPI document.

use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use comvs_core::wire::api::JobState;

use super::AppState;
use super::metrics::StateLabel;
use crate::error::{ApiError, ApiResult};
use crate::store;

pub const OPENAPI_YAML: &str = include_str!("../../../openapi.yaml");

pub async fn healthz() -> &'static str {
    "ok\n"
}

/// Ready when the job store answers and the data directory (and object store) take writes.
pub async fn readyz(State(state): State<AppState>) -> ApiResult<&'static str> {
    sqlx::query("SELECT 1")
        .execute(&state.pool.pool)
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "not_ready",
                format!("job store: {e}"),
            )
        })?;
    if let Some(objects) = &state.objects {
        objects.probe().await.map_err(|e| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "not_ready",
                format!("object store {}: {e}", objects.url),
            )
        })?;
    }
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
    let counts = store::state_counts(&state.pool).await?;
    for s in JobState::ALL {
        let n = counts
            .iter()
            .find(|(k, _)| k == s.as_str())
            .map_or(0, |(_, n)| *n);
        state
            .metrics
            .jobs
            .get_or_create(&StateLabel {
                state: s.as_str().to_owned(),
            })
            .set(n);
    }
    let workers = store::worker_count(&state.pool).await?;
    state.metrics.workers_registered.set(workers);
    Ok((
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        state.metrics.encode(),
    )
        .into_response())
}

pub async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/yaml")], OPENAPI_YAML).into_response()
}
