//! `--retain-days`: finished jobs are deleted, files and all, once they are older than the
//! retention period. Each deletion is logged (and counted on `/metrics`).

use std::time::Duration;

use crate::api::AppState;
use crate::store;

/// How often the sweep runs: a tenth of the period, between 1 s and 1 h.
pub fn period(retain: Duration) -> Duration {
    (retain / 10).clamp(Duration::from_secs(1), Duration::from_secs(3600))
}

/// Deletes every job that finished more than `retain` ago; returns how many went.
pub async fn sweep(state: &AppState, retain: Duration) -> Result<usize, crate::error::ApiError> {
    let now = store::now_ms();
    let before = now - retain.as_millis() as i64;
    let mut deleted = 0;
    for (id, job_state, finished_at) in store::finished_before(&state.pool, before).await? {
        let bytes = store::job_bytes(&state.pool, &id).await?;
        // The row first, as DELETE does: a crash in between leaves an orphan directory, which
        // start-up removes. The condition is checked again in the delete (a retry wins).
        if !store::delete_finished_job(&state.pool, &id, before).await? {
            continue;
        }
        state.remove_job_files(&id).await?;
        let age_days = (now - finished_at) as f64 / 86_400_000.0;
        tracing::info!(
            job = %id,
            state = %job_state,
            age_days = format!("{age_days:.2}"),
            bytes,
            "retention: deleted a finished job and its files"
        );
        state.metrics.jobs_retired.inc();
        state.changed(&id, false);
        deleted += 1;
    }
    Ok(deleted)
}
