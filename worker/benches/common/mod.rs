//! What the benchmarks share: the repository root and the reference tools of
//! `../shared/eval/` (benchmarks only: tests never use `../shared/`).

#![allow(dead_code)] // each bench uses its part

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn repo() -> PathBuf {
    comvs_core::testing::repo_root()
}

/// Runs `../shared/eval/TOOL ARGS --json JSON` and returns the JSON it wrote (null, with the
/// reason on stderr, when the tool is missing or fails).
pub fn run_eval(tool: &str, args: &[&str], json: &Path) -> serde_json::Value {
    let out = Command::new(repo().join("../shared/eval").join(tool))
        .args(args)
        .args(["--json", json.to_str().unwrap()])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            serde_json::from_str(&std::fs::read_to_string(json).unwrap_or_default())
                .unwrap_or(serde_json::Value::Null)
        }
        Ok(o) => {
            eprintln!("{tool}: {}", String::from_utf8_lossy(&o.stderr));
            serde_json::Value::Null
        }
        Err(e) => {
            eprintln!("{tool}: {e}");
            serde_json::Value::Null
        }
    }
}

/// `evaluate --dataset DATASET --mesh MESH`, its JSON beside the mesh as `*.eval.json`.
pub fn evaluate_mesh(dataset: &Path, mesh: &Path) -> serde_json::Value {
    run_eval(
        "evaluate",
        &[
            "--dataset",
            dataset.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
        ],
        &mesh.with_extension("eval.json"),
    )
}
