//! The Prometheus metrics of `/metrics` (OpenMetrics text via `prometheus-client`): request
//! counts and latency histograms by method, route template and status; bytes and job/lease
//! counters; jobs by state and registered workers as gauges read from the store at scrape time.

use std::sync::atomic::AtomicU64;
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::Response;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

use super::AppState;

/// Labels of a request: the route template (`/v1/jobs/{id}`, never the concrete path, so
/// the label set stays small), the method and the status code.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RequestLabels {
    pub method: String,
    pub route: String,
    pub status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StateLabel {
    pub state: String,
}

pub struct Metrics {
    registry: Registry,
    pub requests: Family<RequestLabels, Counter>,
    pub request_seconds: Family<RequestLabels, Histogram>,
    pub upload_bytes: Counter,
    pub artifact_bytes: Counter,
    pub jobs_created: Counter,
    pub leases_granted: Counter,
    pub leases_expired: Counter,
    pub jobs_retired: Counter,
    pub jobs: Family<StateLabel, Gauge>,
    pub workers_registered: Gauge,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut m = Metrics {
            registry: Registry::with_prefix("comvs"),
            requests: Family::default(),
            // 1 ms … ~33 s: from a status poll to a large upload.
            request_seconds: Family::new_with_constructor(|| {
                Histogram::new(exponential_buckets(0.001, 2.0, 16))
            }),
            upload_bytes: Counter::default(),
            artifact_bytes: Counter::default(),
            jobs_created: Counter::default(),
            leases_granted: Counter::default(),
            leases_expired: Counter::default(),
            jobs_retired: Counter::default(),
            jobs: Family::default(),
            workers_registered: Gauge::default(),
        };
        let registry = &mut m.registry;
        registry.register(
            "http_requests",
            "HTTP requests answered, by method, route and status",
            m.requests.clone(),
        );
        registry.register(
            "http_request_duration_seconds",
            "Time to the response head, by method, route and status",
            m.request_seconds.clone(),
        );
        registry.register(
            "upload_bytes",
            "Capture bytes written to disk",
            m.upload_bytes.clone(),
        );
        registry.register(
            "artifact_bytes",
            "Artifact bytes uploaded by workers",
            m.artifact_bytes.clone(),
        );
        registry.register("jobs_created", "Jobs created", m.jobs_created.clone());
        registry.register(
            "leases_granted",
            "Leases handed to workers",
            m.leases_granted.clone(),
        );
        registry.register(
            "leases_expired",
            "Leases that stopped heartbeating",
            m.leases_expired.clone(),
        );
        registry.register(
            "jobs_retired",
            "Finished jobs deleted after --retain-days",
            m.jobs_retired.clone(),
        );
        registry.register("jobs", "Jobs in the store by state", m.jobs.clone());
        registry.register(
            "workers_registered",
            "Workers that ever registered",
            m.workers_registered.clone(),
        );
        m
    }
}

impl Metrics {
    /// The OpenMetrics text of every metric.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String cannot fail");
        out
    }

    /// Counts one answered request and its latency.
    fn record(&self, method: &str, route: String, status: u16, seconds: f64) {
        let labels = RequestLabels {
            method: method.to_owned(),
            route,
            status,
        };
        self.requests.get_or_create(&labels).inc();
        self.request_seconds.get_or_create(&labels).observe(seconds);
    }

    /// The atomic behind a byte counter, for code that counts as it streams.
    pub fn bytes(counter: &Counter) -> &AtomicU64 {
        counter.inner()
    }
}

/// Middleware: counts every request and observes its latency under its route template.
pub async fn observe_requests(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let method = req.method().as_str().to_owned();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unknown".to_owned(), |p| p.as_str().to_owned());
    let response = next.run(req).await;
    state.metrics.record(
        &method,
        route,
        response.status().as_u16(),
        start.elapsed().as_secs_f64(),
    );
    response
}

/// The fallback for paths no route matches: a 404, counted under the route `unmatched` (the
/// route layer above only sees matched routes).
pub async fn unmatched(State(state): State<AppState>, req: Request) -> Response {
    use axum::response::IntoResponse;
    let response = crate::error::ApiError::not_found("no such route").into_response();
    let labels = RequestLabels {
        method: req.method().as_str().to_owned(),
        route: "unmatched".to_owned(),
        status: response.status().as_u16(),
    };
    state.metrics.requests.get_or_create(&labels).inc();
    state
        .metrics
        .request_seconds
        .get_or_create(&labels)
        .observe(0.0);
    response
}
