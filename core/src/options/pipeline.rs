//! The options of a whole reconstruction under the job-option keys, as `comvs reconstruct
//! --option`, `comvs submit --option` and the API's `options` object give them:
//!
//! - `preset`: `paper` (default), `fast` or `quick`, the base every other key overrides;
//! - `max_size`: the longer image side every stage works at;
//! - `method`: `full` (default: MVS → planar Gaussians with mutual supervision → fusion of
//!   the rendered depth → mesh) or `mvs-only` (MVS → mesh);
//! - `init`: `mvs` (default) or `sfm`, the same as `train.init`;
//! - `patchmatch`: `false` trains without PatchMatch rounds and L_pm (the same as
//!   `train.loss.patchmatch=0`);
//! - `mvs.KEY` or a bare `KEY`: a PatchMatch option (`iterations=6`, `filter.max_cost=0.8`);
//! - `train.KEY`: a Gaussian training option (`train.iterations=2000`, `train.init=sfm`);
//! - `mesh.KEY`: a meshing option (`mesh.method=tsdf`, `mesh.clean.long_edge_factor=8`);
//! - `refine`: `true` or `false`, the photometric refinement of the mesh (a `refine` stage
//!   after `mesh`; on by default, see [`REFINE_BY_DEFAULT`] and [`refine_defaults`]);
//! - `refine.KEY`: a refinement option (`refine.iterations=10`); it turns the refinement on
//!   unless `refine=false` is given.
//!
//! `max_size` sets the MVS and meshing size and caps the training size (the fast preset
//! trains at ≤ 320 px while it matches at 640).

use serde::Serialize;
use serde_json::Value;

use super::{
    MeshOptions, OptionError, PatchMatchOptions, RefineOptions, TrainOptions, Validate,
    check_max_size, overrides,
};
use crate::wire::api::JobOptions;

/// The keys, for error messages and help texts.
pub const OPTION_KEYS: &str = "preset, max_size, method, init, patchmatch, [mvs.]<PatchMatch option>, \
     train.<training option>, mesh.<meshing option>, refine, refine.<refinement option>";

/// Whether reconstructions refine their mesh unless told (`refine=true|false`): on, since
/// on both shared captures the refined mesh scores better than the graph cut's on accuracy,
/// Chamfer, F-score and MAE (README, "Mesh refinement").
pub const REFINE_BY_DEFAULT: bool = true;

/// The refinement of a reconstruction at `max_size`: it sees the images at twice the
/// matching size (never above their own, as OpenMVS refines at full resolution after
/// matching at half), and its remeshing keeps faces at the meshing's size (edges split above
/// 6 and collapsed below 1 pixel counted at the matching size).
pub fn refine_defaults(max_size: u32) -> RefineOptions {
    RefineOptions {
        max_size: max_size.saturating_mul(2).min(super::MAX_SIZE_RANGE.1),
        edge_size: max_size,
        ..Default::default()
    }
}

/// The presets `preset` accepts.
pub const PRESETS: [&str; 3] = ["paper", "fast", "quick"];

/// Which pipeline a reconstruction runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// CoMVS-GS: MVS → planar Gaussians with mutual supervision → fusion of the rendered
    /// depth → mesh.
    Full,
    /// The ablation without Gaussians: MVS → mesh of the fused MVS points.
    MvsOnly,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Full => "full",
            Method::MvsOnly => "mvs-only",
        }
    }
}

/// Options of the whole pipeline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipelineOptions {
    pub preset: String,
    pub method: Method,
    pub mvs: PatchMatchOptions,
    pub train: TrainOptions,
    pub mesh: MeshOptions,
    /// The photometric refinement after meshing; `None` when it is off.
    pub refine: Option<RefineOptions>,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        Self::preset("paper").expect("the paper preset exists")
    }
}

impl PipelineOptions {
    /// The options of a named preset, every stage at the preset's image size.
    pub fn preset(name: &str) -> Option<Self> {
        let mvs = PatchMatchOptions::preset(name)?;
        let mesh = MeshOptions {
            max_size: mvs.max_size,
            ..Default::default()
        };
        Some(Self {
            preset: name.to_owned(),
            method: Method::Full,
            mvs,
            train: TrainOptions::preset(name)?,
            refine: REFINE_BY_DEFAULT.then(|| refine_defaults(mesh.max_size)),
            mesh,
        })
    }

    /// Builds and validates the options from `(KEY, VALUE)` pairs. An unknown key, a value of
    /// the wrong type or out of range is an error naming the key as the user wrote it.
    pub fn from_pairs(pairs: &[(String, Value)]) -> Result<Self, OptionError> {
        let mut preset = "paper".to_owned();
        let mut max_size = None;
        let mut method = Method::Full;
        // (the user's key, the key inside the stage's options, value)
        let mut mvs = Vec::new();
        let mut train = Vec::new();
        let mut mesh = Vec::new();
        let mut refine = Vec::new();
        let mut refine_on: Option<bool> = None;
        for (key, value) in pairs {
            match key.as_str() {
                "preset" => {
                    preset = value
                        .as_str()
                        .filter(|p| PRESETS.contains(p))
                        .ok_or_else(|| {
                            OptionError::new(
                                key,
                                format!("{value} is not one of {}", PRESETS.join(", ")),
                            )
                        })?
                        .to_owned();
                }
                "max_size" => {
                    let m = value
                        .as_u64()
                        .and_then(|m| u32::try_from(m).ok())
                        .ok_or_else(|| {
                            OptionError::new(key, format!("{value} is not a size in pixels"))
                        })?;
                    check_max_size(key, m)?;
                    max_size = Some(m);
                }
                "method" => {
                    method = match value.as_str() {
                        Some("full") => Method::Full,
                        Some("mvs-only") => Method::MvsOnly,
                        _ => {
                            return Err(OptionError::new(
                                key,
                                format!("{value} is not one of full, mvs-only"),
                            ));
                        }
                    };
                }
                "init" => train.push((key.clone(), "init".to_owned(), value.clone())),
                "patchmatch" => match value.as_bool() {
                    Some(true) => {}
                    Some(false) => {
                        train.push((key.clone(), "loss.patchmatch".to_owned(), Value::from(0.0)))
                    }
                    None => {
                        return Err(OptionError::new(
                            key,
                            format!("{value} is not true or false"),
                        ));
                    }
                },
                "refine" => {
                    refine_on = Some(value.as_bool().ok_or_else(|| {
                        OptionError::new(key, format!("{value} is not true or false"))
                    })?);
                }
                k => {
                    if let Some(rest) = k.strip_prefix("refine.") {
                        refine.push((key.clone(), rest.to_owned(), value.clone()));
                    } else if let Some(rest) = k.strip_prefix("mesh.") {
                        mesh.push((key.clone(), rest.to_owned(), value.clone()));
                    } else if let Some(rest) = k.strip_prefix("train.") {
                        train.push((key.clone(), rest.to_owned(), value.clone()));
                    } else {
                        // Bare keys are PatchMatch options, as for `comvs mvs --option`.
                        let rest = k.strip_prefix("mvs.").unwrap_or(k).to_owned();
                        mvs.push((key.clone(), rest, value.clone()));
                    }
                }
            }
        }
        let mut base = Self::preset(&preset).expect("checked above");
        if let Some(m) = max_size {
            base.mvs.max_size = m;
            base.mesh.max_size = m;
            base.train.max_size = base.train.max_size.min(m);
        }
        let refine_base = refine_defaults(base.mesh.max_size);
        let refine_opts = apply_as_written(&refine_base, &refine)?;
        let opts = Self {
            preset,
            method,
            mvs: apply_as_written(&base.mvs, &mvs)?,
            train: apply_as_written(&base.train, &train)?,
            mesh: apply_as_written(&base.mesh, &mesh)?,
            refine: refine_on
                .unwrap_or(REFINE_BY_DEFAULT || !refine.is_empty())
                .then_some(refine_opts),
        };
        if opts.mesh.max_size != opts.mvs.max_size {
            return Err(OptionError::new(
                "mesh.max_size",
                "set max_size instead (both stages share it)",
            ));
        }
        opts.validate()?;
        Ok(opts)
    }

    pub fn from_job_options(options: &JobOptions) -> Result<Self, OptionError> {
        let pairs: Vec<(String, Value)> = options
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Self::from_pairs(&pairs)
    }

    /// From CLI `KEY=VALUE` strings.
    pub fn from_strings(options: &[String]) -> Result<Self, OptionError> {
        Self::from_pairs(&overrides::parse_all(options)?)
    }
}

/// Applies stage-relative overrides, blaming errors on the key as the user wrote it.
fn apply_as_written<T: Serialize + serde::de::DeserializeOwned + Validate>(
    base: &T,
    pairs: &[(String, String, Value)],
) -> Result<T, OptionError> {
    let relative: Vec<(String, Value)> = pairs
        .iter()
        .map(|(_, rel, v)| (rel.clone(), v.clone()))
        .collect();
    let as_written = |e: OptionError| -> OptionError {
        match pairs.iter().find(|(_, rel, _)| *rel == e.key) {
            Some((user, _, _)) => OptionError::new(user.clone(), e.message),
            None => e,
        }
    };
    let opts = overrides::apply(base, &relative).map_err(as_written)?;
    opts.validate().map_err(as_written)?;
    Ok(opts)
}

impl Validate for PipelineOptions {
    fn validate(&self) -> Result<(), OptionError> {
        self.mvs.validate().map_err(|e| e.within("mvs"))?;
        self.train.validate().map_err(|e| e.within("train"))?;
        self.mesh.validate().map_err(|e| e.within("mesh"))?;
        match &self.refine {
            Some(r) => r.validate().map_err(|e| e.within("refine")),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn job_options_map_onto_stage_options() {
        let o = PipelineOptions::from_strings(&strings(&[
            "preset=fast",
            "max_size=384",
            "mvs.iterations=2",
            "mesh.clean.long_edge_factor=8",
        ]))
        .unwrap();
        assert_eq!(o.mvs.max_size, 384);
        assert_eq!(o.mesh.max_size, 384);
        assert_eq!(o.mvs.iterations, 2);
        assert_eq!(o.mesh.clean.long_edge_factor, 8.0);
        assert_eq!(
            o.train.max_size, 320,
            "the fast preset trains at 320 px at most"
        );
        let t = PipelineOptions::from_strings(&strings(&["max_size=128", "train.iterations=7"]))
            .unwrap();
        assert_eq!((t.train.max_size, t.train.iterations), (128, 7));
        let bare = PipelineOptions::from_strings(&strings(&["iterations=3"])).unwrap();
        assert_eq!(bare.mvs.iterations, 3);
        assert_eq!(
            PipelineOptions::default(),
            PipelineOptions::preset("paper").unwrap()
        );
        // `refine.KEY` turns the refinement on (at twice the run's image size), `refine=false`
        // off.
        let r = PipelineOptions::from_strings(&strings(&["max_size=256", "refine.iterations=4"]))
            .unwrap()
            .refine
            .unwrap();
        assert_eq!((r.iterations, r.max_size), (4, 512));
        // Its edge lengths count at the matching size.
        assert_eq!((r.edge_size, r.max_edge_px, r.min_edge_px), (256, 6.0, 1.0));
        let off = PipelineOptions::from_strings(&strings(&["refine=false", "refine.iterations=4"]));
        assert_eq!(off.unwrap().refine, None);
        let on = PipelineOptions::from_strings(&strings(&["refine=true"])).unwrap();
        assert_eq!(on.refine.unwrap().max_size, 3200);
        assert_eq!(
            PipelineOptions::default().refine.is_some(),
            REFINE_BY_DEFAULT
        );
    }

    #[test]
    fn bad_options_name_the_key_as_written() {
        for (bad, key) in [
            ("colour=red", "colour"),
            ("preset=slow", "preset"),
            ("preset=bogus", "preset"),
            ("max_size=4", "max_size"),
            ("max_size=-5", "max_size"),
            ("max_size=1e12", "max_size"),
            ("mvs.nope=1", "mvs.nope"),
            ("mvs.iterations=1e12", "mvs.iterations"),
            ("iterations=0", "iterations"),
            ("mesh.graphcut.alpha=0", "mesh.graphcut.alpha"),
            (
                "mesh.clean.long_edge_factor=x",
                "mesh.clean.long_edge_factor",
            ),
            ("mesh.max_size=100", "mesh.max_size"),
            ("train.sh_degree=9", "train.sh_degree"),
            ("train.nope=1", "train.nope"),
            ("refine=maybe", "refine"),
            ("refine.scales=0", "refine.scales"),
            ("refine.nope=1", "refine.nope"),
        ] {
            let e = PipelineOptions::from_strings(&strings(&[bad])).unwrap_err();
            assert_eq!(e.key, key, "{bad}: {e}");
        }
    }
}
