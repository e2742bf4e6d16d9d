//! The folder layout is the data flow (ARCHITECTURE.md): stage modules meet in the shared
//! types of `comvs_core::data` and never reach into each other. This test reads the sources
//! and fails on an import that breaks the layering, so a cycle between `mvs`, `splat`,
//! `mesh` and `export` cannot come back.

use std::path::Path;

/// For each module of `worker/src`, the crate modules it may use. Anything not listed (the
/// pipeline, the agent, `inspect`) is the top layer and may use every stage.
const ALLOWED: &[(&str, &[&str])] = &[
    ("gpu", &[]),
    ("export", &[]),
    ("mvs", &["gpu", "export"]),
    ("splat", &["gpu"]),
    ("mesh", &["export"]),
    ("refine", &["gpu", "mvs", "mesh", "export"]),
];

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The crate modules `line` names as `crate::NAME`, outside comments.
fn crate_uses(line: &str) -> Vec<String> {
    let code = line.split("//").next().unwrap_or("");
    code.match_indices("crate::")
        .map(|(i, _)| {
            code[i + 7..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect()
        })
        .collect()
}

#[test]
fn stage_modules_use_only_what_their_layer_allows() {
    let src = comvs_core::testing::repo_root().join("worker/src");
    let mut violations = Vec::new();
    for (module, allowed) in ALLOWED {
        let mut files = Vec::new();
        let dir = src.join(module);
        if dir.is_dir() {
            rust_files(&dir, &mut files);
        }
        let single = src.join(format!("{module}.rs"));
        if single.is_file() {
            files.push(single);
        }
        assert!(!files.is_empty(), "no sources for module {module}");
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (n, line) in text.lines().enumerate() {
                for used in crate_uses(line) {
                    if used != *module && !allowed.contains(&used.as_str()) {
                        violations.push(format!(
                            "{}:{}: {module} uses crate::{used}",
                            f.strip_prefix(&src).unwrap().display(),
                            n + 1
                        ));
                    }
                }
            }
        }
    }
    assert!(
        violations.is_empty(),
        "layering broken:\n{}",
        violations.join("\n")
    );
}

#[test]
fn the_allowed_imports_have_no_cycle() {
    // Depth-first search over ALLOWED: a module reached again on the current path is a cycle.
    fn visit(m: &str, path: &mut Vec<String>) {
        assert!(
            !path.iter().any(|p| p == m),
            "cycle: {} -> {m}",
            path.join(" -> ")
        );
        path.push(m.to_owned());
        if let Some((_, deps)) = ALLOWED.iter().find(|(n, _)| *n == m) {
            for d in *deps {
                visit(d, path);
            }
        }
        path.pop();
    }
    for (m, _) in ALLOWED {
        visit(m, &mut Vec::new());
    }
}

#[test]
fn comments_and_paths_are_told_apart() {
    assert_eq!(crate_uses("use crate::gpu::{Gpu, Kernel};"), ["gpu"]);
    assert_eq!(
        crate_uses("    // see crate::mesh::clean"),
        Vec::<String>::new()
    );
    assert_eq!(
        crate_uses("let x = crate::mvs::run::run(a, crate::export::gltf::f());"),
        ["mvs", "export"]
    );
}
