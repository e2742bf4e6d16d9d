//! `comvs inspect`: a capture's summary (cameras, images, sparse points, scene bounds and each
//! image's chosen source views), as the JSON contract [`CaptureSummary`] and as text.

use comvs_core::options::{OptionError, Validate, ViewSelectionOptions};
use comvs_core::scene::Capture;
use comvs_core::wire::{CaptureSummary, ViewSummary};

use crate::mvs::view_selection::select_source_views;

/// The summary of a valid capture at `max_size` with up to `source_views` source views.
pub fn capture_summary(
    root: &str,
    capture: &Capture,
    max_size: u32,
    source_views: usize,
) -> Result<CaptureSummary, OptionError> {
    comvs_core::options::check_max_size("max_size", max_size)?;
    let opts = ViewSelectionOptions {
        max_source_views: source_views,
        ..Default::default()
    };
    opts.validate()?;
    let views = capture.views(max_size);
    let selection = select_source_views(capture, &views, &opts);
    Ok(CaptureSummary {
        root: root.to_owned(),
        format: capture.format,
        cameras: capture.cameras.len(),
        images: capture.images.len(),
        points3d: capture.points.len(),
        unused_images: capture
            .unused_images
            .iter()
            .map(|p| {
                p.strip_prefix(&capture.root)
                    .unwrap_or(p)
                    .to_string_lossy()
                    .replace('\\', "/")
            })
            .collect(),
        mean_track_length: capture.mean_track_length(),
        max_size,
        scene_bounds: capture.scene_bounds(),
        view_selection: selection.method.name().into(),
        views: capture
            .images
            .iter()
            .zip(&views)
            .zip(&selection.sources)
            .map(|((im, g), src)| ViewSummary {
                id: im.id,
                name: im.name.clone(),
                size: [g.width, g.height],
                source_views: src
                    .iter()
                    .map(|s| capture.images[s.index].name.clone())
                    .collect(),
                source_scores: src
                    .iter()
                    .map(|s| (s.score * 1000.0).round() / 1000.0)
                    .collect(),
            })
            .collect(),
    })
}

/// The summary as `comvs inspect` prints it.
pub fn summary_text(s: &CaptureSummary, capture: &Capture) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    macro_rules! line {
        ($($t:tt)*) => { let _ = writeln!(out, $($t)*); };
    }
    let fmt3 = |v: [f64; 3]| format!("({:.3}, {:.3}, {:.3})", v[0], v[1], v[2]);
    line!(
        "capture     {} ({:?}, {})",
        s.root,
        s.format,
        capture.model_path.display()
    );
    line!("cameras     {}", s.cameras);
    for c in &capture.cameras {
        line!(
            "  camera {}  {} {}x{}  {:?}",
            c.id,
            c.model.name(),
            c.width,
            c.height,
            c.params
        );
    }
    line!("images      {}", s.images);
    if !s.unused_images.is_empty() {
        line!(
            "            {} file(s) not in the model, skipped: {}",
            s.unused_images.len(),
            s.unused_images.join(", ")
        );
    }
    line!(
        "points3D    {} (mean track length {:.2})",
        s.points3d,
        s.mean_track_length
    );
    let b = &s.scene_bounds;
    if let (Some(lo), Some(hi)) = (b.points_min, b.points_max) {
        line!(
            "bounds      points {} .. {} (2nd-98th percentile)",
            fmt3(lo),
            fmt3(hi)
        );
    }
    line!(
        "            with cameras {} .. {}",
        fmt3(b.min),
        fmt3(b.max)
    );
    line!(
        "views       at max size {}, source views by {}:",
        s.max_size,
        s.view_selection
    );
    let width = s.views.iter().map(|v| v.name.len()).max().unwrap_or(0);
    for v in &s.views {
        let src: Vec<String> = v
            .source_views
            .iter()
            .zip(&v.source_scores)
            .map(|(n, sc)| format!("{n} ({sc:.2})"))
            .collect();
        let list = if src.is_empty() {
            "none (view will be skipped)".to_owned()
        } else {
            src.join(", ")
        };
        line!(
            "  {:width$}  {}x{}  -> {list}",
            v.name,
            v.size[0],
            v.size[1]
        );
    }
    out
}
