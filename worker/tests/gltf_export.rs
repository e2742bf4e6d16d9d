//! glTF export checked by the Khronos glTF validator (npm `gltf-validator`, installed on first
//! use into the target directory; `COMVS_GLTF_VALIDATOR_DIR` points at an existing install) and
//! rendered by a real glTF renderer: three.js in headless Chromium (npm `three` and
//! `playwright-core`, installed the same way; Debian's `chromium`, skipped when absent).

use std::path::{Path, PathBuf};
use std::process::Command;

use comvs_core::data::Mesh;
use comvs_worker::export::gltf::to_glb;

const VALIDATOR: &str = "gltf-validator@2.0.0-dev.3.10";

/// Pinned renderer packages: three.js's GLTFLoader is what most web viewers use.
const RENDERER: [&str; 2] = ["three@0.187.0", comvs_core::testing::PLAYWRIGHT];

fn validator_dir() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        std::env::var_os("COMVS_GLTF_VALIDATOR_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| comvs_core::testing::npm_packages("gltf-validator", &[VALIDATOR]))
    })
    .clone()
}

fn renderer_dir() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| comvs_core::testing::npm_packages("gltf-renderer", &RENDERER))
        .clone()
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

/// A wall standing upright in the captures' Z-up world, facing −Y: its upper half one colour,
/// its lower half another (sRGB bytes, as meshes carry them).
const UPPER: [u8; 3] = [200, 70, 40];
const LOWER: [u8; 3] = [60, 100, 190];

fn two_coloured_wall() -> Mesh {
    let mut m = Mesh::default();
    for (z0, z1, colour) in [(0.02, 1.0, UPPER), (-1.0, -0.02, LOWER)] {
        let base = m.positions.len() as u32;
        m.positions.extend([
            [-1.0, 0.0, z0],
            [1.0, 0.0, z0],
            [1.0, 0.0, z1],
            [-1.0, 0.0, z1],
        ]);
        m.colors.extend([colour; 4]);
        // Counter-clockwise seen from −Y, so the normals face the viewer.
        m.triangles
            .extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
    }
    m.compute_normals();
    m
}

/// Renders `glb` with three.js in headless Chromium (worker/tests/gltf/render.mjs); `None` when
/// Chromium is not installed.
fn render(glb: &Path, variant: &str) -> Option<serde_json::Value> {
    let Some(chromium) = comvs_core::testing::chromium() else {
        eprintln!("skipped: Chromium is not installed (apt-get install chromium)");
        return None;
    };
    let script = comvs_core::testing::repo_root().join("worker/tests/gltf/render.mjs");
    let out = Command::new("node")
        .arg(script)
        .arg(renderer_dir())
        .arg(glb)
        .arg(variant)
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node");
    let result: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "renderer output: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert!(out.status.success(), "render failed: {result}");
    Some(result)
}

fn mean_colour(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap_or_else(|| panic!("no pixels: {v}"));
    [0, 1, 2].map(|k| a[k].as_f64().unwrap())
}

/// Brightness of a rendered colour against the colour the capture saw (both sRGB, 0–255).
fn brightness_ratio(rendered: [f64; 3], expected: [u8; 3]) -> f64 {
    rendered.iter().sum::<f64>() / expected.iter().map(|&c| c as f64).sum::<f64>()
}

#[test]
fn glb_renders_as_captured_in_three_js() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wall.glb");
    std::fs::write(&path, to_glb(&two_coloured_wall(), Some([0.0, 0.0, 1.0]))).unwrap();
    let Some(image) = render(&path, "as-is") else {
        return;
    };
    // Upright: the Y-up node stands the Z-up wall up, facing the front camera, so it fills
    // much of the frame with its upper half at the top. Lying flat, it would be seen edge-on.
    let pixels = image["object_pixels"].as_f64().unwrap();
    let frame = image["width"].as_f64().unwrap() * image["height"].as_f64().unwrap();
    assert!(
        pixels > 0.2 * frame,
        "the wall is not facing the camera: {image}"
    );
    let (top, bottom) = (mean_colour(&image["top"]), mean_colour(&image["bottom"]));
    assert!(
        top[0] > top[2] && bottom[2] > bottom[0],
        "upside down or mixed up: {image}"
    );
    // Neither black nor washed out: under light that gives a front-facing white surface
    // white, each half shows the captured colour (sRGB), each channel within 12 levels.
    for (rendered, expected) in [(top, UPPER), (bottom, LOWER)] {
        for k in 0..3 {
            assert!(
                (rendered[k] - expected[k] as f64).abs() < 12.0,
                "rendered {rendered:?}, captured {expected:?}: {image}"
            );
        }
    }
    // The checks have teeth: the glTF default material (what a file without one gets)
    // renders dark (about half as bright, even lit head-on), and sRGB bytes read as linear
    // colour render washed out.
    let dark = render(&path, "default-material").unwrap();
    let ratio = brightness_ratio(mean_colour(&dark["top"]), UPPER);
    assert!(
        ratio < 0.65,
        "default material brightness ×{ratio:.2}: {dark}"
    );
    let washed = render(&path, "srgb-as-linear").unwrap();
    let ratio = brightness_ratio(mean_colour(&washed["bottom"]), LOWER);
    assert!(
        ratio > 1.25,
        "sRGB-as-linear brightness ×{ratio:.2}: {washed}"
    );
    eprintln!("as exported: {image}\ndefault material: {dark}\nsRGB as linear: {washed}");
}
