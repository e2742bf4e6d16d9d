//! The HTTP API under `/v1` plus operations endpoints. [`ROUTES`] lists every route the
//! router serves; a test checks it against `openapi.yaml` both ways.

pub mod auth;
pub mod client;
pub mod dashboard;
pub mod extract;
pub mod metrics;
pub mod ops;
pub mod stream;
pub mod upload;
pub mod worker;

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use axum::Router;
use axum::routing::{get, post};
use tokio::sync::{Notify, RwLock, broadcast};

use crate::config::Config;
use crate::error::ApiError;

/// Shared state of the running server.
#[derive(Clone)]
pub struct AppState(pub Arc<Inner>);

pub struct Inner {
    pub config: Config,
    pub pool: crate::store::Db,
    /// Job ids whose state or progress changed (server-sent events listen here).
    pub changes: broadcast::Sender<String>,
    /// Woken when a job becomes leasable (long-polling lease requests wait here).
    pub queue: Notify,
    /// Token hash → scope, for tokens from flags and those already looked up in the store.
    pub tokens: RwLock<HashMap<String, auth::Scope>>,
    /// (job, path) of uploads in progress: one writer per file.
    pub uploads_in_progress: std::sync::Mutex<HashSet<(String, String)>>,
    pub metrics: metrics::Metrics,
    /// Serialized job views for `GET /v1/jobs/{id}`, which dashboards poll: served without a
    /// database round trip while no job has changed since (see [`AppState::changed`]).
    pub views: std::sync::Mutex<HashMap<String, CachedView>>,
    /// Bumped on every change; a cached view is valid only for the generation it was read in.
    pub generation: std::sync::atomic::AtomicU64,
    /// Held from the quota check to the insert of a new job, so two creations cannot both
    /// fit into the same free space (`--max-disk-gb`).
    pub quota: tokio::sync::Mutex<()>,
    pub auth_failures: auth::AuthFailures,
    /// This process among the replicas sharing a PostgreSQL store (its own change notices
    /// come back to it and are skipped).
    pub replica_id: String,
    /// The object store holding the files (`--artifacts s3://…`); `None`: the data directory.
    pub objects: Option<Arc<crate::objects::Objects>>,
}

pub struct CachedView {
    pub generation: u64,
    pub at: std::time::Instant,
    pub json: axum::body::Bytes,
}

impl std::ops::Deref for AppState {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

impl AppState {
    pub fn new(
        config: Config,
        pool: crate::store::Db,
        objects: Option<Arc<crate::objects::Objects>>,
    ) -> Self {
        let mut tokens = HashMap::new();
        for t in &config.client_tokens {
            tokens.insert(auth::hash_token(t), auth::Scope::Client);
        }
        for t in &config.worker_tokens {
            tokens.insert(auth::hash_token(t), auth::Scope::Worker);
        }
        let auth_failures = auth::AuthFailures::new(config.auth_failures_per_minute);
        AppState(Arc::new(Inner {
            config,
            pool,
            changes: broadcast::channel(1024).0,
            queue: Notify::new(),
            tokens: RwLock::new(tokens),
            uploads_in_progress: Default::default(),
            metrics: metrics::Metrics::default(),
            views: Default::default(),
            generation: AtomicU64::new(0),
            quota: Default::default(),
            auth_failures,
            replica_id: random_id("", 8),
            objects,
        }))
    }

    /// Tells event streams (and, when `leasable`, waiting workers) that a job changed; on
    /// PostgreSQL the other replicas hear of it too (see [`crate::replicas`]).
    pub fn changed(&self, job_id: &str, leasable: bool) {
        self.changed_here(job_id, leasable);
        if self.pool.is_postgres() {
            crate::replicas::announce(self, job_id, leasable);
        }
    }

    /// Removes a job's files (after its row is gone), wherever they live; none is fine.
    pub async fn remove_job_files(&self, id: &str) -> Result<(), crate::error::ApiError> {
        match &self.objects {
            Some(objects) => objects.remove_job(id).await,
            None => Ok(crate::files::remove_job_dir(&self.config.jobs_dir(), id).await?),
        }
    }

    /// [`AppState::changed`] for this process only.
    pub fn changed_here(&self, job_id: &str, leasable: bool) {
        self.generation
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let _ = self.changes.send(job_id.to_owned());
        if leasable {
            self.queue.notify_waiters();
        }
    }
}

/// `prefix` + `bytes` random bytes in lower-case hex: job, worker and lease ids, tokens.
pub fn random_id(prefix: &str, bytes: usize) -> String {
    let mut b = vec![0u8; bytes];
    getrandom::fill(&mut b).expect("OS random source");
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!("{prefix}{hex}")
}

/// Every (method, path) the router serves, in `openapi.yaml` path syntax.
pub const ROUTES: &[(&str, &str)] = &[
    ("get", "/healthz"),
    ("get", "/readyz"),
    ("get", "/metrics"),
    ("get", "/openapi.yaml"),
    ("get", "/"),
    ("get", "/ui/{file}"),
    ("get", "/v1/events"),
    ("post", "/v1/jobs"),
    ("get", "/v1/jobs"),
    ("get", "/v1/jobs/{id}"),
    ("delete", "/v1/jobs/{id}"),
    ("get", "/v1/jobs/{id}/files"),
    ("put", "/v1/jobs/{id}/files/{path}"),
    ("head", "/v1/jobs/{id}/files/{path}"),
    ("post", "/v1/jobs/{id}/commit"),
    ("post", "/v1/jobs/{id}/cancel"),
    ("post", "/v1/jobs/{id}/retry"),
    ("get", "/v1/jobs/{id}/events"),
    ("get", "/v1/jobs/{id}/log"),
    ("get", "/v1/jobs/{id}/artifacts/{path}"),
    ("post", "/v1/workers"),
    ("get", "/v1/workers"),
    ("post", "/v1/workers/{id}/lease"),
    ("post", "/v1/leases/{lease}/heartbeat"),
    ("get", "/v1/leases/{lease}/files/{path}"),
    ("put", "/v1/leases/{lease}/artifacts/{path}"),
    ("get", "/v1/leases/{lease}/artifacts/{path}"),
    ("post", "/v1/leases/{lease}/checkpoint"),
    ("post", "/v1/leases/{lease}/complete"),
    ("post", "/v1/leases/{lease}/fail"),
];

/// The largest JSON request body (413 `too_large` above it).
pub const MAX_JSON: usize = 2 << 20;
/// The largest job-creation body (its file list).
pub const MAX_CREATE_JSON: usize = 16 << 20;
/// The largest heartbeat message and failure message stored (they are served with the job).
pub const MAX_MESSAGE_BYTES: usize = 4096;
/// The largest metrics object a worker may complete a job with (stored and served with it).
pub const MAX_METRICS_BYTES: usize = 4 << 20;

pub fn router(state: AppState) -> Router {
    use axum::routing::put;
    Router::new()
        .route("/healthz", get(ops::healthz))
        .route("/readyz", get(ops::readyz))
        .route("/metrics", get(ops::metrics))
        .route("/openapi.yaml", get(ops::openapi))
        .route("/", get(dashboard::index))
        .route("/ui/{file}", get(dashboard::asset))
        .route("/v1/events", get(dashboard::events))
        .route(
            "/v1/jobs",
            // A job's file list may be long (about 150 bytes a file): 16 MiB here.
            post(client::create_job)
                .layer(axum::extract::DefaultBodyLimit::max(MAX_CREATE_JSON))
                .get(client::list_jobs),
        )
        .route(
            "/v1/jobs/{id}",
            get(client::get_job).delete(client::delete_job),
        )
        .route("/v1/jobs/{id}/files", get(upload::list_files))
        .route(
            "/v1/jobs/{id}/files/{*path}",
            put(upload::upload_file).head(upload::file_status),
        )
        .route("/v1/jobs/{id}/commit", post(client::commit))
        .route("/v1/jobs/{id}/cancel", post(client::cancel))
        .route("/v1/jobs/{id}/retry", post(client::retry))
        .route("/v1/jobs/{id}/events", get(client::events))
        .route("/v1/jobs/{id}/log", get(client::log))
        .route("/v1/jobs/{id}/artifacts/{*path}", get(client::download))
        .route(
            "/v1/workers",
            post(worker::register).get(dashboard::workers),
        )
        .route("/v1/workers/{id}/lease", post(worker::lease))
        .route("/v1/leases/{lease}/heartbeat", post(worker::heartbeat))
        .route("/v1/leases/{lease}/files/{*path}", get(worker::fetch_input))
        .route(
            "/v1/leases/{lease}/artifacts/{*path}",
            put(worker::upload_artifact).get(worker::fetch_artifact),
        )
        .route("/v1/leases/{lease}/checkpoint", post(worker::checkpoint))
        .route(
            "/v1/leases/{lease}/complete",
            // The metrics ride along: their own limit applies, with room for the outputs.
            post(worker::complete).layer(axum::extract::DefaultBodyLimit::max(
                MAX_METRICS_BYTES + (1 << 20),
            )),
        )
        .route("/v1/leases/{lease}/fail", post(worker::fail))
        // After routing, so each request is labelled with its route template.
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            metrics::observe_requests,
        ))
        .fallback(metrics::unmatched)
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                axum::http::StatusCode::METHOD_NOT_ALLOWED,
                "method_not_allowed",
                "method not allowed on this route",
            )
        })
        // JSON bodies up to 2 MiB (job creation: 16 MiB); file uploads stream and are not
        // limited by this.
        .layer(axum::extract::DefaultBodyLimit::max(MAX_JSON))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}
