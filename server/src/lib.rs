//! The CoMVS-GS job-queue service: HTTP API (axum), job store (sqlx: SQLite or PostgreSQL), leases for
//! worker processes, the file store for captures and artifacts. It never runs reconstruction
//! and never links wgpu: workers speak to it over HTTP.

pub mod api;
pub mod cli;
pub mod config;
pub mod error;
pub mod files;
pub mod head_check;
pub mod lifecycle;
pub mod objects;
pub mod replicas;
pub mod retention;
pub mod store;
pub mod testing;

use std::time::Duration;

pub use api::{AppState, router};
pub use config::Config;

/// Opens the store (running migrations), sweeps orphaned job directories and returns the
/// state the router serves.
pub async fn open(config: Config) -> Result<AppState, Box<dyn std::error::Error + Send + Sync>> {
    tokio::fs::create_dir_all(config.jobs_dir()).await?;
    let pool = store::open_url(&config.database_url()).await?;
    // Directories of deleted jobs whose removal a crash interrupted.
    let known: std::collections::HashSet<String> =
        store::all_job_ids(&pool).await?.into_iter().collect();
    let objects = match &config.artifacts {
        None => None,
        Some(url) => Some(std::sync::Arc::new(objects::Objects::open(url).await?)),
    };
    if let Some(objects) = &objects {
        // Objects of deleted jobs whose removal a crash interrupted. Uploads in progress are
        // kept: parts are whole objects another replica may still be adding to.
        for id in objects.job_ids().await? {
            if !known.contains(&id) {
                tracing::info!(job = %id, "removing the objects of a deleted job");
                objects.remove_job(&id).await?;
            }
        }
    }
    let mut dir = tokio::fs::read_dir(config.jobs_dir()).await?;
    while let Some(entry) = dir.next_entry().await? {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !known.contains(&name) {
            tracing::info!(dir = %entry.path().display(), "removing files of a deleted job");
            files::remove_job_dir(&config.jobs_dir(), &name).await?;
        } else {
            // With replicas on one PostgreSQL store (and one shared data directory), young
            // ones may be another replica's uploads in progress.
            let untouched = if pool.is_postgres() {
                Duration::from_secs(60)
            } else {
                Duration::ZERO
            };
            let n = files::remove_partial_artifacts_untouched(&config.jobs_dir(), &name, untouched)
                .await?;
            if n > 0 {
                tracing::info!(job = %name, n, "removed artifact uploads cut off by a restart");
            }
        }
    }
    // Workers could not heartbeat while the server was down: leases get one TTL from now
    // rather than expiring at once and re-running jobs their workers are still on.
    let until = store::now_ms() + config.lease_ttl.as_millis() as i64;
    let n = store::extend_running_leases(&pool, until).await?;
    if n > 0 {
        tracing::info!(n, "running leases given one TTL to resume their heartbeats");
    }
    Ok(AppState::new(config, pool, objects))
}

/// Serves until `shutdown` resolves; the lease reaper (and, with `--retain-days`, the
/// retention sweep) runs alongside.
pub async fn serve(
    state: AppState,
    listener: tokio::net::TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let listener_task = state
        .pool
        .is_postgres()
        .then(|| tokio::spawn(replicas::listen(state.clone())));
    let reaper_state = state.clone();
    let period =
        (state.config.lease_ttl / 4).clamp(Duration::from_millis(200), Duration::from_secs(5));
    let reaper = tokio::spawn(async move {
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            if let Err(e) = api::worker::expire_leases(&reaper_state).await {
                tracing::error!("lease reaper: {e}");
            }
        }
    });
    let retention = state.config.retain.map(|retain| {
        let state = state.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(retention::period(retain));
            loop {
                tick.tick().await;
                if let Err(e) = retention::sweep(&state, retain).await {
                    tracing::error!("retention sweep: {e}");
                }
            }
        })
    });
    let app = router(state);
    // No Nagle delay: small JSON answers to polling clients go out at once.
    use axum::serve::ListenerExt;
    // Malformed first request heads get our JSON errors, not hyper's empty ones.
    let listener = head_check::ScreenedListener::new(listener)?.tap_io(|tcp| {
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!("TCP_NODELAY: {e}");
        }
    });
    // The peer address feeds the failed-authentication limit.
    let app = app.into_make_service_with_connect_info::<std::net::SocketAddr>();
    let result = axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await;
    reaper.abort();
    if let Some(l) = listener_task {
        l.abort();
    }
    if let Some(r) = retention {
        r.abort();
    }
    result
}
