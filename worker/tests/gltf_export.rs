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
        colors: vec![[255, 0, 0], [0, 128, 0], [0, 0, 64], [200, 200, 200]],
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
    // What viewers need to show it as captured (interop issue, found 4), read back with the
    // `gltf` crate: a non-metallic material on the primitive, linear colours, the Z-up world
    // turned Y-up; the geometry as written.
    let doc = gltf::Gltf::from_slice(&glb).expect("the gltf crate reads it");
    let blob = doc.blob.as_deref().expect("a BIN chunk");
    let node = doc.nodes().next().unwrap();
    let (_, rotation, _) = node.transform().decomposed();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    assert!(
        (rotation[0] + h).abs() < 1e-6
            && rotation[1] == 0.0
            && rotation[2] == 0.0
            && (rotation[3] - h).abs() < 1e-6,
        "{rotation:?}"
    );
    let primitive = node.mesh().unwrap().primitives().next().unwrap();
    let material = primitive.material();
    assert_eq!(material.pbr_metallic_roughness().metallic_factor(), 0.0);
    assert!(material.double_sided());
    let mesh = tetrahedron();
    let reader = primitive.reader(|_| Some(blob));
    let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    assert_eq!(positions, mesh.positions);
    let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
    assert_eq!(
        indices,
        mesh.triangles.iter().flatten().copied().collect::<Vec<_>>()
    );
    let colours: Vec<[f32; 4]> = reader.read_colors(0).unwrap().into_rgba_f32().collect();
    for (c, s) in colours.iter().zip(&mesh.colors) {
        for k in 0..3 {
            let srgb = s[k] as f32 / 255.0;
            let linear = if srgb <= 0.04045 {
                srgb / 12.92
            } else {
                ((srgb + 0.055) / 1.055).powf(2.4)
            };
            assert!((c[k] - linear).abs() < 1e-4, "{c:?} vs sRGB {s:?}");
        }
    }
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
