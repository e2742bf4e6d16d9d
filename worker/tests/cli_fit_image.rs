//! `comvs fit-image` as a user runs it: outputs written, PSNR as the last line, bad input
//! refused.

use std::process::Command;

use comvs_core::testing;
use comvs_worker::splat::Gaussians;

#[test]
fn fit_image_writes_render_splats_and_metrics() {
    let image = testing::sample().join("images/0004.png");
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("fit");
    let out = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args(["fit-image", image.to_str().unwrap()])
        .args([
            "--iters",
            "40",
            "--splats",
            "300",
            "--max-size",
            "48",
            "--sh-degree",
            "1",
        ])
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().unwrap();
    let psnr: f64 = last.strip_prefix("psnr=").expect(last).parse().unwrap();
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("metrics.json")).unwrap()).unwrap();
    assert!((metrics["psnr"].as_f64().unwrap() - psnr).abs() < 0.01);
    assert!(
        psnr > metrics["psnr_initial"].as_f64().unwrap(),
        "no progress: {stdout}"
    );
    let png = image::open(out_dir.join("render.png")).unwrap();
    assert_eq!((png.width(), png.height()), (48, 36));
    let splats = Gaussians::read_ply(&out_dir.join("splats.ply")).unwrap();
    assert_eq!((splats.len(), splats.sh_degree), (300, 1));
}

#[test]
fn fit_image_refuses_a_missing_image() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_comvs"))
        .args(["fit-image", "/nonexistent.png", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.png"));
}
