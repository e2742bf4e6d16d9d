//! The reconstruction as stages with progress and checkpoints, the one entry point both
//! `comvs reconstruct` and the worker process use. Today it is the MVS-only pipeline:
//!
//! - `mvs`: PatchMatch depth + normal maps, filtering, fusion → `WORK/mvs/` (checkpoint:
//!   `mvs/fused.ply` + sidecars, and the depth maps when the mesher needs them);
//! - `mesh`: graph cut (or TSDF) → `WORK/mesh.glb`, `WORK/mesh.ply`, `WORK/metrics.json`.
//!
//! A run can resume after a finished stage whose checkpoint files are already in `WORK`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::wire::api::JobOptions;
use serde::Serialize;

use crate::gpu::Gpu;
use crate::mesh::run::{MeshMethod, MeshMetrics, MeshOptions};
use crate::mvs::patchmatch::{MvsStage, PatchMatchOptions};
use crate::scene::Capture;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Mvs,
    Mesh,
}

pub const STAGES: [Stage; 2] = [Stage::Mvs, Stage::Mesh];

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Mvs => "mvs",
            Stage::Mesh => "mesh",
        }
    }

    pub fn parse(s: &str) -> Option<Stage> {
        STAGES.into_iter().find(|st| st.name() == s)
    }

    /// The part of the whole job this stage covers, as (start, end) fractions.
    fn span(self) -> (f64, f64) {
        match self {
            Stage::Mvs => (0.0, 0.9),
            Stage::Mesh => (0.9, 1.0),
        }
    }
}

/// Options of the whole pipeline.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineOptions {
    pub mvs: PatchMatchOptions,
    pub mesh: MeshOptions,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        let mvs = PatchMatchOptions::paper();
        let mesh = MeshOptions {
            max_size: mvs.max_size,
            ..Default::default()
        };
        Self { mvs, mesh }
    }
}

/// Keys of job options: `preset` (`paper` | `fast`), `max_size`, PatchMatch options as
/// `mvs.<option>` or bare (`iterations=6`, `filter.max_cost=0.8`), meshing options as
/// `mesh.<option>` (`mesh.method=tsdf`, `mesh.clean.long_edge_factor=8`).
pub const OPTION_KEYS: &str = "preset, max_size, [mvs.]<PatchMatch option>, mesh.<meshing option>";

impl PipelineOptions {
    /// Builds the options from `KEY=VALUE` pairs (VALUE parsed as JSON, bare words as
    /// strings), as `comvs reconstruct --option` and job options give them.
    pub fn from_pairs(pairs: &[(String, serde_json::Value)]) -> Result<Self, String> {
        let mut preset = "paper".to_owned();
        let mut max_size = None;
        let mut mvs = Vec::new();
        let mut mesh = Vec::new();
        for (key, value) in pairs {
            let text = match value {
                serde_json::Value::String(s) => s.clone(),
                v => v.to_string(),
            };
            match key.as_str() {
                "preset" => preset = text,
                "max_size" => {
                    let m: u32 = text
                        .parse()
                        .ok()
                        .filter(|&m| m >= 16)
                        .ok_or_else(|| format!("max_size: {text:?} is not a size ≥ 16"))?;
                    max_size = Some(m);
                }
                k => {
                    if let Some(rest) = k.strip_prefix("mesh.") {
                        mesh.push(format!("{rest}={text}"));
                    } else {
                        // Bare keys are PatchMatch options, as for `comvs mvs --option`.
                        let rest = k.strip_prefix("mvs.").unwrap_or(k);
                        mvs.push(format!("{rest}={text}"));
                    }
                }
            }
        }
        let mut mvs_opts = PatchMatchOptions::preset(&preset)
            .ok_or_else(|| format!("preset: {preset:?} is not one of paper, fast"))?;
        if let Some(m) = max_size {
            mvs_opts.max_size = m;
        }
        let mvs_opts = mvs_opts
            .with_overrides(&mvs)
            .map_err(|e| format!("{e}\n(pipeline options: {OPTION_KEYS})"))?;
        let base_mesh = MeshOptions {
            max_size: mvs_opts.max_size,
            ..Default::default()
        };
        let mesh_opts: MeshOptions = crate::overrides::apply(&base_mesh, &mesh)?;
        if mesh_opts.max_size != mvs_opts.max_size {
            return Err("mesh.max_size: set max_size instead (both stages share it)".into());
        }
        Ok(Self {
            mvs: mvs_opts,
            mesh: mesh_opts,
        })
    }

    pub fn from_job_options(options: &JobOptions) -> Result<Self, String> {
        let pairs: Vec<(String, serde_json::Value)> = options
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Self::from_pairs(&pairs)
    }

    /// From CLI `KEY=VALUE` strings.
    pub fn from_strings(options: &[String]) -> Result<Self, String> {
        let pairs: Vec<_> = options
            .iter()
            .map(|o| crate::overrides::parse(o))
            .collect::<Result<_, _>>()?;
        Self::from_pairs(&pairs)
    }
}

/// What a run reports while it works.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// `fraction` of the whole job is done; `message` says what runs now.
    Progress {
        stage: Stage,
        fraction: f64,
        message: String,
    },
    /// `stage` finished; `files` (relative to WORK) are what a later run resumes from.
    Checkpoint { stage: Stage, files: Vec<String> },
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Bad input or options: another attempt cannot succeed.
    #[error("{0}")]
    Invalid(String),
    /// Anything else (GPU, I/O): another attempt may succeed.
    #[error("{0}")]
    Failed(String),
}

impl PipelineError {
    pub fn retryable(&self) -> bool {
        matches!(self, PipelineError::Failed(_))
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// Result files relative to WORK: `mesh.glb`, `mesh.ply`, `metrics.json`.
    pub files: Vec<String>,
    /// What `metrics.json` holds.
    pub metrics: serde_json::Value,
    pub mesh: MeshMetrics,
}

/// Runs the stages after `resume_after` (all when None) on the capture at `capture`.
pub fn run(
    capture: &Capture,
    work: &Path,
    opts: &PipelineOptions,
    resume_after: Option<Stage>,
    on_event: &mut dyn FnMut(Event),
) -> Result<Outputs, PipelineError> {
    std::fs::create_dir_all(work)
        .map_err(|e| PipelineError::Failed(format!("{}: {e}", work.display())))?;
    let mvs_dir = work.join("mvs");
    let mut stage_seconds = serde_json::Map::new();
    let mut mvs_metrics = None;

    if resume_after.is_none() {
        let t = Instant::now();
        let gpu = Gpu::new().map_err(|e| PipelineError::Failed(e.to_string()))?;
        let mut progress = |s: MvsStage, done: usize, total: usize| {
            let (a, b, name) = match s {
                MvsStage::Load => (0.0, 0.1, "loading views"),
                MvsStage::Photometric => (0.1, 0.6, "patchmatch"),
                MvsStage::Geometric => (0.6, 0.9, "geometric consistency"),
                MvsStage::Refine => (0.1, 0.9, "refining"),
                MvsStage::Fusion => (0.9, 1.0, "fusing"),
            };
            let within = a + (b - a) * done as f64 / total.max(1) as f64;
            let (s0, s1) = Stage::Mvs.span();
            on_event(Event::Progress {
                stage: Stage::Mvs,
                fraction: s0 + (s1 - s0) * within,
                message: format!("{name} {done}/{total}"),
            });
        };
        let out = crate::mvs::run::run(&gpu, capture, &opts.mvs, &mvs_dir, &mut progress).map_err(
            |e| match e {
                crate::mvs::patchmatch::MvsError::Options(m) => PipelineError::Invalid(m),
                crate::mvs::patchmatch::MvsError::Load(e) => PipelineError::Invalid(e.to_string()),
                e => PipelineError::Failed(e.to_string()),
            },
        )?;
        if out.cloud.is_empty() {
            return Err(PipelineError::Invalid(
                "MVS fused no points: the views do not overlap or the capture has no texture"
                    .into(),
            ));
        }
        mvs_metrics = Some(serde_json::to_value(&out.metrics).expect("json"));
        stage_seconds.insert("mvs".into(), t.elapsed().as_secs_f64().into());
        on_event(Event::Checkpoint {
            stage: Stage::Mvs,
            files: checkpoint_files(work, opts)?,
        });
    }

    let t = Instant::now();
    let (s0, _) = Stage::Mesh.span();
    on_event(Event::Progress {
        stage: Stage::Mesh,
        fraction: s0,
        message: format!(
            "meshing ({})",
            match opts.mesh.method {
                MeshMethod::Graphcut => "graph cut",
                MeshMethod::Tsdf => "tsdf",
            }
        ),
    });
    let depth = (opts.mesh.method == MeshMethod::Tsdf).then(|| mvs_dir.join("depth"));
    let (_, mesh_metrics) = crate::mesh::run::run(
        capture,
        &mvs_dir.join("fused.ply"),
        depth.as_deref(),
        &opts.mesh,
        work,
    )
    .map_err(|e| PipelineError::Failed(e.to_string()))?;
    stage_seconds.insert("mesh".into(), t.elapsed().as_secs_f64().into());

    // metrics.json: the mesh metrics (as `comvs mesh` writes them) plus the MVS metrics and
    // seconds per stage.
    let mut metrics = serde_json::to_value(&mesh_metrics).expect("json");
    if mvs_metrics.is_none() {
        mvs_metrics = std::fs::read_to_string(mvs_dir.join("metrics.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok());
    }
    metrics["mvs"] = mvs_metrics.unwrap_or(serde_json::Value::Null);
    metrics["stage_seconds"] = serde_json::Value::Object(stage_seconds);
    metrics["resumed_after"] = resume_after.map_or(serde_json::Value::Null, |s| s.name().into());
    std::fs::write(
        work.join("metrics.json"),
        serde_json::to_string_pretty(&metrics).expect("json"),
    )
    .map_err(|e| PipelineError::Failed(format!("metrics.json: {e}")))?;
    on_event(Event::Checkpoint {
        stage: Stage::Mesh,
        files: Vec::new(),
    });
    Ok(Outputs {
        files: ["mesh.glb", "mesh.ply", "metrics.json"]
            .into_iter()
            .map(String::from)
            .collect(),
        metrics,
        mesh: mesh_metrics,
    })
}

/// Files after the MVS stage that the mesh stage reads.
fn checkpoint_files(work: &Path, opts: &PipelineOptions) -> Result<Vec<String>, PipelineError> {
    let mut files = vec![PathBuf::from("mvs/metrics.json")];
    let list = |dir: &Path, keep: &dyn Fn(&str) -> bool| -> Result<Vec<PathBuf>, PipelineError> {
        let mut out = Vec::new();
        let entries = std::fs::read_dir(work.join(dir))
            .map_err(|e| PipelineError::Failed(format!("{}: {e}", dir.display())))?;
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if keep(&name) {
                out.push(dir.join(name));
            }
        }
        out.sort();
        Ok(out)
    };
    files.extend(list(Path::new("mvs"), &|n| n.starts_with("fused.ply"))?);
    if opts.mesh.method == MeshMethod::Tsdf {
        files.extend(list(Path::new("mvs/depth"), &|_| true)?);
    }
    Ok(files
        .into_iter()
        .map(|p| p.to_string_lossy().replace('\\', "/"))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_options_map_onto_stage_options() {
        let o = PipelineOptions::from_strings(&[
            "preset=fast".into(),
            "max_size=384".into(),
            "mvs.iterations=2".into(),
            "mesh.clean.long_edge_factor=8".into(),
        ])
        .unwrap();
        assert_eq!(o.mvs.max_size, 384);
        assert_eq!(o.mesh.max_size, 384);
        assert_eq!(o.mvs.iterations, 2);
        assert_eq!(o.mesh.clean.long_edge_factor, 8.0);
        let e = PipelineOptions::from_strings(&["colour=red".into()]).unwrap_err();
        assert!(e.contains("unknown option \"colour\""), "{e}");
        let bare = PipelineOptions::from_strings(&["iterations=3".into()]).unwrap();
        assert_eq!(bare.mvs.iterations, 3);
        assert!(PipelineOptions::from_strings(&["preset=slow".into()]).is_err());
        assert!(PipelineOptions::from_strings(&["max_size=4".into()]).is_err());
        assert!(PipelineOptions::from_strings(&["mvs.nope=1".into()]).is_err());
    }
}
