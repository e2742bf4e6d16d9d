//! The mesh for a fixed input, byte for byte: `comvs mesh` on fused points checked in under
//! `tests/fixtures/bunny-small-fused-128/` (the bundled sample's MVS output at `--preset fast
//! --max-size 128`) must write exactly the files whose SHA-256 is below. Refactors change no
//! result; a change that means to change the mesh updates these digests and says why (the
//! glb last changed when the gltf crate took over writing it, same content; both last changed
//! when the error-bounded simplification became the default, 777 → 769 faces — with
//! `--option simplify_error=0` the PLY is the one before, 7be17901…; both last changed
//! when the graph cut's inside weight was split between σ/4 and σ behind each sample, 769 →
//! 759 faces, d104a2bb… unsimplified).
//!
//! To regenerate: `comvs mesh samples/bunny-small --points
//! worker/tests/fixtures/bunny-small-fused-128/fused.ply --out DIR --max-size 128` and
//! `sha256sum DIR/mesh.glb DIR/mesh.ply`.

use std::process::Command;

use comvs_core::checksum::sha256_file;
use comvs_core::testing;

const MESH_GLB_SHA256: &str = "6da2274d9fe3bc130ca2f727a91998ed33d976ee8aa6d960fad6f46929eb2ece";
const MESH_PLY_SHA256: &str = "f2b0d27cfce9e0567edd0c975822d0124ab49cdaf25abc5387202b6023ecd8f2";

#[test]
fn the_mesh_of_a_fixed_input_is_unchanged_byte_for_byte() {
    let root = testing::repo_root();
    let out = tempfile::tempdir().unwrap();
    // A relative --points path is relative to where the command runs (it was resolved inside
    // --out once).
    let o = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .current_dir(&root)
        .arg("mesh")
        .arg(testing::sample())
        .arg("--points")
        .arg("worker/tests/fixtures/bunny-small-fused-128/fused.ply")
        .arg("--out")
        .arg(out.path())
        .args(["--max-size", "128"])
        .output()
        .expect("run comvs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        sha256_file(&out.path().join("mesh.glb")).unwrap(),
        MESH_GLB_SHA256,
        "mesh.glb changed"
    );
    assert_eq!(
        sha256_file(&out.path().join("mesh.ply")).unwrap(),
        MESH_PLY_SHA256,
        "mesh.ply changed"
    );
}
