//! glTF export checked by the Khronos glTF validator (npm `gltf-validator`, installed on first
//! use into the target directory; `COMVS_GLTF_VALIDATOR_DIR` points at an existing install).

use std::path::{Path, PathBuf};
use std::process::Command;

use comvs_core::data::Mesh;
use comvs_worker::export::gltf::to_glb;

const VALIDATOR: &str = "gltf-validator@2.0.0-dev.3.10";

fn validator_dir() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(install_validator).clone()
}

fn install_validator() -> PathBuf {
    if let Some(d) = std::env::var_os("COMVS_GLTF_VALIDATOR_DIR") {
        return PathBuf::from(d);
    }
    // target/<profile>/deps/this-test → target/gltf-validator
    let exe = std::env::current_exe().unwrap();
    let dir = exe.ancestors().nth(3).unwrap().join("gltf-validator");
    if !dir.join("node_modules/gltf-validator").is_dir() {
        std::fs::create_dir_all(&dir).unwrap();
        let status = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(&dir)
            .arg(VALIDATOR)
            .status()
            .expect("npm (Node.js) is needed to run the glTF validator");
        assert!(status.success(), "npm install {VALIDATOR} failed");
    }
    dir
}

fn validate(path: &Path) -> serde_json::Value {
    let script = comvs_core::testing::repo_root().join("worker/tests/gltf/validate.mjs");
    let out = Command::new("node")
        .arg(script)
        .arg(validator_dir())
        .arg(path)
        .output()
        .expect("node");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|_| panic!("validator output: {}", String::from_utf8_lossy(&out.stderr)));
    assert!(out.status.success(), "{path:?} has errors: {report}");
    report
}

fn tetrahedron() -> Mesh {
    let mut m = Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        colors: vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]],
        triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        normals: Vec::new(),
    };
    m.compute_normals();
    m
}

#[test]
fn glb_passes_the_khronos_validator() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.glb");
    let glb = to_glb(&tetrahedron(), Some([0.0, 0.0, 1.0]));
    std::fs::write(&path, &glb).unwrap();
    let report = validate(&path);
    assert_eq!(report["errors"], 0);
    assert_eq!(report["warnings"], 0, "{report}");
    // What viewers need to show it as captured (interop issue, found 4): a non-metallic
    // material on the primitive, linear u16 colours, the Z-up world turned Y-up.
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let material = &doc["materials"][doc["meshes"][0]["primitives"][0]["material"]
        .as_u64()
        .unwrap() as usize];
    assert_eq!(material["pbrMetallicRoughness"]["metallicFactor"], 0.0);
    assert_eq!(doc["accessors"][2]["componentType"], 5123);
    let q: Vec<f64> = serde_json::from_value(doc["nodes"][0]["rotation"].clone()).unwrap();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!(
        (q[0] + h).abs() < 1e-12 && q[1] == 0.0 && q[2] == 0.0 && (q[3] - h).abs() < 1e-12,
        "{q:?}"
    );
}

#[test]
fn empty_mesh_is_a_valid_glb() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.glb");
    std::fs::write(&path, to_glb(&Mesh::default(), None)).unwrap();
    validate(&path);
}

#[test]
fn mesh_ply_has_the_declared_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.ply");
    tetrahedron().write_ply(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    assert_eq!(bytes.len() - end, 4 * 27 + 4 * 13);
}
