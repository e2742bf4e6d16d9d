//! API errors: every failure is JSON `{"error": {"code", "message"}}` with a real status code.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use comvs_core::wire::api::{ErrorBody, ErrorDetail, Problem};

#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    pub problems: Option<Vec<Problem>>,
    /// Seconds for a `Retry-After` header (429).
    pub retry_after: Option<u64>,
}

impl std::error::Error for ApiError {}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            problems: None,
            retry_after: None,
        }
    }

    pub fn bad_request(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, code, message)
    }

    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }

    pub fn conflict(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, code, message)
    }

    pub fn too_large(message: impl Into<String>) -> Self {
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, "too_large", message)
    }

    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", message)
    }

    pub fn job_not_found(id: &str) -> Self {
        Self::not_found(format!("no job {id:?}"))
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}): {}", self.status, self.code, self.message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if self.status.is_server_error() {
            tracing::error!(code = self.code, "{}", self.message);
        }
        let body = ErrorBody {
            error: ErrorDetail {
                code: self.code.to_owned(),
                message: self.message,
                problems: self.problems,
            },
        };
        let mut res = (self.status, axum::Json(body)).into_response();
        if let Some(s) = self.retry_after {
            res.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, s.into());
        }
        res
    }
}

/// SQLite's SQLITE_FULL (13): the database could not grow.
const SQLITE_FULL: &str = "13";
/// PostgreSQL's disk_full (SQLSTATE 53100).
const POSTGRES_DISK_FULL: &str = "53100";

/// Whether a job-store error is the disk being full.
pub fn store_is_full(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(d) => d
            .code()
            .is_some_and(|c| c == SQLITE_FULL || c == POSTGRES_DISK_FULL),
        sqlx::Error::Io(io) => disk_is_full(io),
        _ => false,
    }
}

/// Whether a file error is the disk (or the user's quota) being full.
pub fn disk_is_full(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    )
}

impl ApiError {
    /// 507: the server's disk is full. Deleting jobs frees space (DELETE works on a full disk).
    pub fn insufficient_storage(what: &str, e: impl std::fmt::Display) -> Self {
        Self::new(
            StatusCode::INSUFFICIENT_STORAGE,
            "insufficient_storage",
            format!("{what}: the server's disk is full ({e}); delete finished jobs to free space"),
        )
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        if store_is_full(&e) {
            return ApiError::insufficient_storage("job store", e);
        }
        ApiError::internal(format!("job store: {e}"))
    }
}

impl From<std::io::Error> for ApiError {
    fn from(e: std::io::Error) -> Self {
        if disk_is_full(&e) {
            return ApiError::insufficient_storage("file store", e);
        }
        ApiError::internal(format!("file store: {e}"))
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
