//! WGSL sources from `shaders/`, embedded at build time, and the include mechanism.
//!
//! A line `#include "common/NAME.wgsl"` is replaced by that file's text. Each file is included at
//! most once per composed shader (later includes of the same file are dropped), so helpers may
//! include each other freely; a cycle or an unknown file is an error. Paths are relative to
//! `shaders/`. The table below must list every `.wgsl` file (a test checks it).

use std::collections::HashSet;

macro_rules! shader_table {
    ($($path:literal),* $(,)?) => {
        /// Every WGSL file under `shaders/`, by path relative to it.
        pub const SHADERS: &[(&str, &str)] = &[
            $(($path, include_str!(concat!("../../../shaders/", $path)))),*
        ];
    };
}

shader_table!(
    "common/dispatch.wgsl",
    "common/finite.wgsl",
    "common/image.wgsl",
    "common/lanes.wgsl",
    "common/loss.wgsl",
    "common/loss_rgb.wgsl",
    "common/loss_scalars.wgsl",
    "common/multiview.wgsl",
    "common/patchmatch.wgsl",
    "common/ncc.wgsl",
    "common/radix.wgsl",
    "common/scan.wgsl",
    "common/splat_backward.wgsl",
    "common/splat.wgsl",
    "common/splat_gaussian.wgsl",
    "common/splat_grad_cas.wgsl",
    "common/splat_grad_native.wgsl",
    "common/splat_records.wgsl",
    "common/ssim.wgsl",
    "common/tiles.wgsl",
    "common/window.wgsl",
    "grey.wgsl",
    "loss_depth.wgsl",
    "loss_depth_normal.wgsl",
    "loss_depth_normal_grad.wgsl",
    "loss_flatten.wgsl",
    "loss_flatten_count.wgsl",
    "loss_multiview_geometric.wgsl",
    "loss_multiview_photometric.wgsl",
    "loss_rgb_grad.wgsl",
    "loss_rgb_rows.wgsl",
    "loss_ssim.wgsl",
    "loss_ssim_moments.wgsl",
    "patchmatch_init.wgsl",
    "patchmatch_propagate.wgsl",
    "patchmatch_upsample.wgsl",
    "pyramid_downsample.wgsl",
    "refine_lookup.wgsl",
    "refine_raster.wgsl",
    "scan_add.wgsl",
    "scan_blocks.wgsl",
    "scan_blocks_subgroup.wgsl",
    "seed_from_render.wgsl",
    "sort_radix_histogram.wgsl",
    "sort_radix_histogram_subgroup.wgsl",
    "sort_radix_scatter.wgsl",
    "sort_radix_scatter_subgroup.wgsl",
    "splat_adam.wgsl",
    "splat_densify_stats.wgsl",
    "splat_bound_intersections.wgsl",
    "splat_emit.wgsl",
    "splat_gather_counts.wgsl",
    "splat_project.wgsl",
    "splat_project_backward.wgsl",
    "splat_rasterize.wgsl",
    "splat_rasterize_subgroup.wgsl",
    "splat_rasterize_backward.wgsl",
    "splat_rasterize_backward_subgroup.wgsl",
    "splat_tile_ranges.wgsl",
);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShaderError {
    #[error("unknown shader file {0:?} (not in gpu::shader::SHADERS)")]
    Unknown(String),
    #[error("{file}:{line}: malformed #include (expected #include \"common/NAME.wgsl\")")]
    BadInclude { file: String, line: usize },
    #[error("include cycle: {0}")]
    Cycle(String),
}

pub fn source(path: &str) -> Option<&'static str> {
    SHADERS.iter().find(|(p, _)| *p == path).map(|(_, s)| *s)
}

/// The WGSL for `path` with all includes resolved.
pub fn compose(path: &str) -> Result<String, ShaderError> {
    compose_with(path, &source)
}

/// [`compose`] over an arbitrary source lookup (tests use in-memory files).
pub fn compose_with(
    path: &str,
    lookup: &dyn Fn(&str) -> Option<&'static str>,
) -> Result<String, ShaderError> {
    let mut out = String::new();
    let mut done = HashSet::new();
    let mut stack = Vec::new();
    expand(path, lookup, &mut out, &mut done, &mut stack)?;
    Ok(out)
}

fn expand(
    path: &str,
    lookup: &dyn Fn(&str) -> Option<&'static str>,
    out: &mut String,
    done: &mut HashSet<String>,
    stack: &mut Vec<String>,
) -> Result<(), ShaderError> {
    if stack.iter().any(|p| p == path) {
        stack.push(path.to_owned());
        return Err(ShaderError::Cycle(stack.join(" -> ")));
    }
    if !done.insert(path.to_owned()) {
        return Ok(());
    }
    let text = lookup(path).ok_or_else(|| ShaderError::Unknown(path.to_owned()))?;
    stack.push(path.to_owned());
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        if let Some(rest) = trimmed.strip_prefix("#include") {
            let name = rest
                .trim()
                .strip_prefix('"')
                .and_then(|r| r.strip_suffix('"'))
                .ok_or_else(|| ShaderError::BadInclude {
                    file: path.to_owned(),
                    line: i + 1,
                })?;
            expand(name, lookup, out, done, stack)?;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    stack.pop();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake(path: &str) -> Option<&'static str> {
        match path {
            "a.wgsl" => Some("#include \"common/b.wgsl\"\n#include \"common/c.wgsl\"\nfn a() {}"),
            "common/b.wgsl" => Some("#include \"common/c.wgsl\"\nfn b() {}"),
            "common/c.wgsl" => Some("fn c() {}"),
            "loop.wgsl" => Some("#include \"common/loop2.wgsl\""),
            "common/loop2.wgsl" => Some("#include \"loop.wgsl\""),
            "bad.wgsl" => Some("#include common/c.wgsl"),
            _ => None,
        }
    }

    #[test]
    fn includes_resolve_once_in_dependency_order() {
        let s = compose_with("a.wgsl", &fake).unwrap();
        assert_eq!(s, "fn c() {}\nfn b() {}\nfn a() {}\n");
    }

    #[test]
    fn include_errors_are_reported() {
        assert!(matches!(
            compose_with("loop.wgsl", &fake),
            Err(ShaderError::Cycle(_))
        ));
        assert!(matches!(
            compose_with("bad.wgsl", &fake),
            Err(ShaderError::BadInclude { line: 1, .. })
        ));
        assert!(matches!(
            compose_with("nope.wgsl", &fake),
            Err(ShaderError::Unknown(_))
        ));
    }
}
