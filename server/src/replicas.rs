//! Several server replicas on one PostgreSQL store: each tells the others when a job changed
//! (`NOTIFY comvs_changes`), so server-sent events, cached job views and long-polling lease
//! requests on every replica see changes made on any of them. SQLite has one server and needs
//! none of this.

use std::time::Duration;

use sqlx::postgres::PgListener;

use crate::AppState;

/// The notification channel.
pub const CHANNEL: &str = "comvs_changes";

/// A notice's payload: `{replica} {+|-} {job}` (`+`: the job may now be leased).
fn payload(replica: &str, job_id: &str, leasable: bool) -> String {
    format!("{replica} {} {job_id}", if leasable { '+' } else { '-' })
}

/// (replica, job, leasable) from a payload; `None` for one we did not send.
fn parse(payload: &str) -> Option<(&str, &str, bool)> {
    let mut parts = payload.splitn(3, ' ');
    let replica = parts.next()?;
    let leasable = match parts.next()? {
        "+" => true,
        "-" => false,
        _ => return None,
    };
    Some((replica, parts.next()?, leasable))
}

/// Sends the notice for a change made here (in the background: callers are not held up).
pub fn announce(state: &AppState, job_id: &str, leasable: bool) {
    let pool = state.pool.pool.clone();
    let payload = payload(&state.replica_id, job_id, leasable);
    tokio::spawn(async move {
        let sent = sqlx::query("SELECT pg_notify($1, $2)")
            .bind(CHANNEL)
            .bind(&payload)
            .execute(&pool)
            .await;
        if let Err(e) = sent {
            tracing::warn!("change notice {payload:?} not sent: {e}");
        }
    });
}

/// Listens for the other replicas' notices until the process ends. A lost connection is
/// re-established; notices sent meanwhile are missed, which costs at most a cached view's
/// lifetime (1 s) and one long-poll period, as lease requests re-check the queue.
pub async fn listen(state: AppState) {
    let mut delay = Duration::from_millis(200);
    loop {
        match listen_once(&state).await {
            Ok(()) => return,
            Err(e) => {
                tracing::warn!(
                    "change notices from other replicas: {e}; reconnecting in {delay:?}"
                );
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(Duration::from_secs(5));
            }
        }
    }
}

async fn listen_once(state: &AppState) -> Result<(), sqlx::Error> {
    let mut listener = PgListener::connect(&state.pool.url).await?;
    listener.listen(CHANNEL).await?;
    // Whatever changed while we were not listening: cached views are dropped and waiting
    // lease requests look at the queue again.
    state
        .generation
        .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    state.queue.notify_waiters();
    loop {
        let notice = listener.recv().await?;
        match parse(notice.payload()) {
            Some((replica, _, _)) if replica == state.replica_id => {}
            Some((_, job, leasable)) => state.changed_here(job, leasable),
            None => tracing::debug!("unknown change notice {:?}", notice.payload()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payloads_round_trip() {
        assert_eq!(
            parse(&payload("r1", "job9", true)),
            Some(("r1", "job9", true))
        );
        assert_eq!(
            parse(&payload("r1", "job9", false)),
            Some(("r1", "job9", false))
        );
        assert_eq!(parse("r1 ? job9"), None);
        assert_eq!(parse("r1"), None);
    }
}
