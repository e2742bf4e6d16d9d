//! Progress on stderr while a pipeline runs.

use comvs_core::scene::Capture;
use comvs_worker::pipeline::{Event, Outputs, Pipeline, PipelineError};
use std::path::Path;

/// Progress on stderr: a bar on a terminal. Where stderr is not one (a log file, CI, `nohup`)
/// the bar draws nothing, so a plain line is printed instead on each change of stage and at
/// most every [`PLAIN_PROGRESS_EVERY`] within one: a redirected run still shows where it is.
pub(crate) struct Progress {
    bar: indicatif::ProgressBar,
    plain: Option<PlainProgress>,
}

struct PlainProgress {
    start: std::time::Instant,
    /// The stage and time of the last line printed.
    last: Option<(String, std::time::Instant)>,
}

const PLAIN_PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_secs(30);

impl Progress {
    /// `template` is indicatif's; `{prefix}` shows the stage.
    pub(crate) fn new(template: &str) -> Self {
        use std::io::IsTerminal;
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(template)
                .expect("template")
                .progress_chars("=> "),
        );
        let plain = (!std::io::stderr().is_terminal()).then(|| PlainProgress {
            start: std::time::Instant::now(),
            last: None,
        });
        Self { bar, plain }
    }

    pub(crate) fn update(&mut self, stage: &str, fraction: f64, message: String) {
        if let Some(p) = &mut self.plain {
            let now = std::time::Instant::now();
            let due = match &p.last {
                None => true,
                Some((last, at)) => last != stage || now - *at >= PLAIN_PROGRESS_EVERY,
            };
            if due {
                eprintln!(
                    "[{:>6.0} s] {stage} {:>3.0} %  {message}",
                    (now - p.start).as_secs_f64(),
                    fraction * 100.0
                );
                p.last = Some((stage.to_owned(), now));
            }
        }
        self.bar.set_prefix(stage.to_owned());
        self.bar.set_message(message);
        self.bar.set_position((fraction * 1000.0) as u64);
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// Runs `pipeline` with progress on stderr ([`Progress`]).
pub(crate) fn run_with_progress(
    pipeline: &Pipeline,
    capture: &Capture,
    work: &Path,
) -> Result<Outputs, PipelineError> {
    let mut progress =
        Progress::new("{prefix:>5} [{bar:40}] {percent:>3}%  {msg}  {elapsed_precise} (eta {eta})");
    let mut on_event = |e: Event| {
        if let Event::Progress {
            stage,
            fraction,
            message,
        } = e
        {
            progress.update(stage.name(), fraction, message);
        }
    };
    let result = pipeline.run(capture, work, None, &mut on_event);
    progress.finish();
    result
}
