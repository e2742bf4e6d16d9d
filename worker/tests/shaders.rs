//! Every WGSL file is embedded, composes, and passes naga's validator.

use std::path::Path;

use comvs_worker::gpu::shader::{SHADERS, compose};

fn wgsl_files(dir: &Path, base: &Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            wgsl_files(&p, base, out);
        } else if p.extension().is_some_and(|x| x == "wgsl") {
            out.push(
                p.strip_prefix(base)
                    .unwrap()
                    .to_str()
                    .unwrap()
                    .replace('\\', "/"),
            );
        }
    }
}

fn validate(name: &str, source: &str) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
}

#[test]
fn every_wgsl_file_is_embedded() {
    let dir = comvs_core::testing::repo_root().join("shaders");
    let mut on_disk = Vec::new();
    wgsl_files(&dir, &dir, &mut on_disk);
    on_disk.sort();
    let mut embedded: Vec<String> = SHADERS.iter().map(|(p, _)| p.to_string()).collect();
    embedded.sort();
    assert_eq!(
        on_disk, embedded,
        "gpu::shader::SHADERS must list every file in shaders/"
    );
}

#[test]
fn every_shader_composes_and_validates() {
    for (path, _) in SHADERS {
        // Helpers are checked on their own too: they must be valid modules by themselves.
        let source = compose(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        validate(path, &source);
        let entry_points = source.matches("@compute").count();
        if path.starts_with("common/") {
            assert_eq!(entry_points, 0, "{path}: helpers have no entry points");
        } else {
            assert_eq!(entry_points, 1, "{path}: one entry point per file");
        }
    }
}
