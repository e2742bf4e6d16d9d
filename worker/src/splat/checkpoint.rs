//! The trainer's resumable checkpoint (`checkpoint/` in the stage folder): `state.json` (the
//! header: iteration, optimiser step, RNG, view order, metrics so far, the views with an L_pm
//! target, the trained background colour), `state.bin` (parameters and both Adam moments),
//! `stats.bin` (densification's view-space gradient statistics, `STATS_PER_SPLAT` floats a
//! splat, so the next densification after a resume sees what it would have seen) and
//! `targets/STEM.pfm` (L_pm's targets). `state.json` is renamed into place last: it is what
//! makes a checkpoint.

use std::path::{Path, PathBuf};

use comvs_core::data::view_file_stem;
use comvs_core::formats::pfm::write_pfm;
use serde::{Deserialize, Serialize};

use super::densify::{HostState, STATS_PER_SPLAT};
use super::train::{TrainError, TrainMetrics, TrainView, io};
use crate::gpu::{Gpu, GpuBuffer, GpuError};

/// The checkpoint's header (`checkpoint/state.json`; the floats are in `state.bin`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct CheckpointHeader {
    pub(super) iteration: u32,
    pub(super) stride: usize,
    pub(super) splats: usize,
    pub(super) sh_degree: u32,
    pub(super) adam_step: u32,
    pub(super) rng: u64,
    pub(super) order: Vec<usize>,
    pub(super) reset_done: bool,
    pub(super) metrics: TrainMetrics,
    /// Names of the views with an L_pm target, saved as `checkpoint/targets/STEM.pfm`.
    #[serde(default)]
    pub(super) targets: Vec<String>,
    /// The trained background colour (its Adam moments restart on a resume: 3 values that
    /// re-warm within a few iterations). `None` in checkpoints from before it was kept.
    #[serde(default)]
    pub(super) background: Option<[f32; 3]>,
}

pub(super) const CHECKPOINT_DIR: &str = "checkpoint";

/// L_pm's target depth of one view (0 = none) on the device and the host.
pub(super) struct Target {
    pub(super) buffer: GpuBuffer<f32>,
    pub(super) valid: usize,
    pub(super) depth: Vec<f32>,
}

impl Target {
    pub(super) fn upload(gpu: &Gpu, depth: Vec<f32>) -> Result<Self, GpuError> {
        Ok(Self {
            buffer: gpu.upload("L_pm target", &depth)?,
            valid: depth.iter().filter(|&&d| d > 0.0).count(),
            depth,
        })
    }
}

fn target_path(dir: &Path, v: &TrainView) -> PathBuf {
    dir.join(CHECKPOINT_DIR)
        .join("targets")
        .join(format!("{}.pfm", view_file_stem(&v.name)))
}

pub(super) fn read_target(dir: &Path, v: &TrainView) -> Result<Vec<f32>, TrainError> {
    let path = target_path(dir, v);
    let bad = |message: String| TrainError::Checkpoint {
        path: path.clone(),
        message,
    };
    let pfm = comvs_core::formats::pfm::read_pfm(&path).map_err(|e| bad(e.to_string()))?;
    let (w, h) = (v.geometry.width, v.geometry.height);
    if (pfm.width, pfm.height, pfm.channels) != (w, h, 1) {
        return Err(bad(format!(
            "{}x{}x{}, the view trains at {w}x{h}x1",
            pfm.width, pfm.height, pfm.channels
        )));
    }
    Ok(pfm.data)
}

pub(super) fn write_checkpoint(
    out: &Path,
    header: &CheckpointHeader,
    host: &HostState,
    stats: &[f32],
    views: &[TrainView],
    targets: &[Option<Target>],
) -> Result<Vec<String>, TrainError> {
    let dir = out.join(CHECKPOINT_DIR);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    // The targets first: state.json, renamed into place last, is what makes a checkpoint.
    let mut files = Vec::new();
    for (v, t) in views.iter().zip(targets) {
        let Some(t) = t else { continue };
        let path = target_path(out, v);
        let parent = path.parent().expect("inside checkpoint/");
        std::fs::create_dir_all(parent).map_err(io(parent))?;
        let (w, h) = (v.geometry.width, v.geometry.height);
        write_pfm(&path, w, h, 1, &t.depth).map_err(io(&path))?;
        files.push(format!(
            "{CHECKPOINT_DIR}/targets/{}.pfm",
            view_file_stem(&v.name)
        ));
    }
    let bin = dir.join("state.bin");
    let mut bytes: Vec<u8> = Vec::with_capacity(host.params.len() * 12);
    for part in [&host.params, &host.m, &host.v] {
        bytes.extend_from_slice(bytemuck::cast_slice(part));
    }
    // Written beside, then renamed: a crash never leaves a torn checkpoint.
    let tmp = dir.join("state.bin.part");
    std::fs::write(&tmp, &bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &bin).map_err(io(&bin))?;
    write_stats(&dir, stats)?;
    files.push(format!("{CHECKPOINT_DIR}/{STATS}"));
    let json = dir.join("state.json");
    let tmp = dir.join("state.json.part");
    std::fs::write(&tmp, serde_json::to_string(header).expect("json")).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &json).map_err(io(&json))?;
    files.push(format!("{CHECKPOINT_DIR}/state.bin"));
    files.push(format!("{CHECKPOINT_DIR}/state.json"));
    Ok(files)
}

/// Whether `dir` holds a checkpoint [`train`] can resume from.
pub fn has_checkpoint(dir: &Path) -> bool {
    dir.join(CHECKPOINT_DIR).join("state.json").is_file()
}

/// The densification statistics' file in `checkpoint/`.
const STATS: &str = "stats.bin";

/// Writes `checkpoint/stats.bin` (beside, then renamed).
fn write_stats(dir: &Path, stats: &[f32]) -> Result<(), TrainError> {
    let path = dir.join(STATS);
    let tmp = dir.join("stats.bin.part");
    std::fs::write(&tmp, bytemuck::cast_slice(stats)).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))
}

/// The statistics of `splats` splats from `checkpoint/stats.bin`; `None` when the checkpoint
/// has none (written before they were kept: they start from zero, as they did then).
fn read_stats(dir: &Path, splats: usize) -> Result<Option<Vec<f32>>, TrainError> {
    let path = dir.join(STATS);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(&path)(e)),
    };
    let floats: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    if bytes.len() == splats * STATS_PER_SPLAT * 4 {
        return Ok(Some(floats));
    }
    // Written before the absolute gradient was kept (gradient, views): it starts from zero.
    if bytes.len() == splats * 2 * 4 {
        return Ok(Some(
            floats
                .chunks_exact(2)
                .flat_map(|p| [p[0], 0.0, p[1]])
                .collect(),
        ));
    }
    Err(TrainError::Checkpoint {
        path,
        message: format!(
            "{} bytes, {splats} splats need {}",
            bytes.len(),
            splats * STATS_PER_SPLAT * 4
        ),
    })
}

/// The header, the parameters with their moments, and the densification statistics (`None`
/// for a checkpoint without them).
pub(super) fn read_checkpoint(
    dir: &Path,
    stride: usize,
) -> Result<(CheckpointHeader, HostState, Option<Vec<f32>>), TrainError> {
    let json = dir.join(CHECKPOINT_DIR).join("state.json");
    let bad = |message: String| TrainError::Checkpoint {
        path: json.clone(),
        message,
    };
    let text = std::fs::read_to_string(&json).map_err(|e| bad(e.to_string()))?;
    let header: CheckpointHeader = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    if header.stride != stride {
        return Err(bad(format!(
            "records of {} floats, these options need {stride} (another sh_degree?)",
            header.stride
        )));
    }
    let bin = dir.join(CHECKPOINT_DIR).join("state.bin");
    let bytes = std::fs::read(&bin).map_err(|e| bad(format!("state.bin: {e}")))?;
    let floats = header.splats * stride;
    if bytes.len() != floats * 12 {
        return Err(bad(format!(
            "state.bin holds {} bytes, {} splats need {}",
            bytes.len(),
            header.splats,
            floats * 12
        )));
    }
    let all: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let host = HostState {
        stride,
        params: all[..floats].to_vec(),
        m: all[floats..2 * floats].to_vec(),
        v: all[2 * floats..].to_vec(),
    };
    let stats = read_stats(&dir.join(CHECKPOINT_DIR), header.splats)?;
    Ok((header, host, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn densification_statistics_round_trip_and_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let stats: Vec<f32> = (0..15).map(|i| i as f32 * 0.25 - 1.0).collect();
        write_stats(dir.path(), &stats).unwrap();
        assert_eq!(read_stats(dir.path(), 5).unwrap(), Some(stats.clone()));
        // The older layout of two floats a splat (gradient, views) reads with a zero
        // absolute gradient.
        write_stats(dir.path(), &[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(
            read_stats(dir.path(), 2).unwrap(),
            Some(vec![1.0, 0.0, 2.0, 3.0, 0.0, 4.0])
        );
        write_stats(dir.path(), &stats).unwrap();
        // Another splat count: refused, naming the file.
        let e = read_stats(dir.path(), 6).unwrap_err().to_string();
        assert!(e.contains("stats.bin") && e.contains("6 splats"), "{e}");
        // An older checkpoint without the file: none, not an error.
        let empty = tempfile::tempdir().unwrap();
        assert_eq!(read_stats(empty.path(), 5).unwrap(), None);
    }
}
