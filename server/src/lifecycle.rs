//! The job state machine, in one place: every state change in the store asks [`next`] first,
//! and an event a state does not accept is a 409 for the caller.

use comvs_core::wire::api::JobState;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// The client committed a fully uploaded, valid capture.
    Commit,
    /// A worker took the job.
    Lease,
    Complete,
    /// The attempt failed; `retry` when the failure is retryable and attempts remain.
    Fail {
        retry: bool,
    },
    /// The lease stopped heartbeating; `retry` when attempts remain.
    Expire {
        retry: bool,
    },
    Cancel,
    /// The client asked for another round after a failure or cancellation.
    Retry,
}

impl Event {
    fn verb(self) -> &'static str {
        match self {
            Event::Commit => "commit",
            Event::Lease => "lease",
            Event::Complete => "complete",
            Event::Fail { .. } => "fail",
            Event::Expire { .. } => "expire",
            Event::Cancel => "cancel",
            Event::Retry => "retry",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot {verb} a job that is {from}")]
pub struct InvalidTransition {
    pub from: JobState,
    pub verb: &'static str,
}

pub fn next(from: JobState, event: Event) -> Result<JobState, InvalidTransition> {
    use JobState::*;
    let to = match (from, event) {
        (Uploading, Event::Commit) => Queued,
        (Queued, Event::Lease) => Running,
        (Running, Event::Complete) => Succeeded,
        (Running, Event::Fail { retry } | Event::Expire { retry }) => {
            if retry {
                Queued
            } else {
                Failed
            }
        }
        (Uploading | Queued | Running, Event::Cancel) => Canceled,
        (Failed | Canceled, Event::Retry) => Queued,
        _ => {
            return Err(InvalidTransition {
                from,
                verb: event.verb(),
            });
        }
    };
    Ok(to)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EVENTS: [Event; 9] = [
        Event::Commit,
        Event::Lease,
        Event::Complete,
        Event::Fail { retry: true },
        Event::Fail { retry: false },
        Event::Expire { retry: true },
        Event::Expire { retry: false },
        Event::Cancel,
        Event::Retry,
    ];

    #[test]
    fn terminal_states_accept_only_retry() {
        for s in [JobState::Succeeded, JobState::Failed, JobState::Canceled] {
            for e in EVENTS {
                let ok = next(s, e).is_ok();
                assert_eq!(
                    ok,
                    e == Event::Retry && s != JobState::Succeeded,
                    "{s} {e:?}"
                );
            }
        }
    }

    #[test]
    fn happy_path_and_retries() {
        let s = next(JobState::Uploading, Event::Commit).unwrap();
        let s = next(s, Event::Lease).unwrap();
        assert_eq!(next(s, Event::Expire { retry: true }), Ok(JobState::Queued));
        assert_eq!(next(s, Event::Fail { retry: false }), Ok(JobState::Failed));
        assert_eq!(next(s, Event::Complete), Ok(JobState::Succeeded));
        let e = next(JobState::Queued, Event::Commit).unwrap_err();
        assert_eq!(e.to_string(), "cannot commit a job that is queued");
    }
}
