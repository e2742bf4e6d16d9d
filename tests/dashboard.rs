//! The dashboard in a real browser (dashboard issue, deliverable 3): headless Chromium,
//! driven by playwright-core (tests/dashboard/dashboard.mjs), against a real server and
//! worker. It signs in (a worker token and an unknown one are refused), finds 1,000 jobs
//! listed, uploads the bundled sample from a folder picker, watches the job reach
//! `succeeded` with the progress moving, opens the detail page and sees the 3D viewer draw
//! the mesh, cancels a second job from the jobs page, and is sent back to sign-in by a
//! revoked token. Screenshots land in `$COMVS_DASHBOARD_SHOTS` when set (the README's are
//! from there). Skipped without Chromium (`apt-get install chromium`).

use std::process::{Command, Stdio};
use std::time::Instant;

use serde_json::{Value, json};

mod common;

const CLIENT: &str = "dashboard-client";
const WORKER: &str = "dashboard-worker";

#[test]
fn the_dashboard_signs_in_uploads_watches_views_and_cancels() {
    let Some(chromium) = comvs_core::testing::chromium() else {
        eprintln!("skipped: Chromium is not installed (apt-get install chromium)");
        return;
    };
    let packages =
        comvs_core::testing::npm_packages("dashboard-browser", &[comvs_core::testing::PLAYWRIGHT]);
    let tmp = tempfile::tempdir().unwrap();
    let (_server, url) = common::server(
        &tmp.path().join("data"),
        "127.0.0.1:0",
        (CLIENT, WORKER),
        &[],
    );
    let _worker = common::Proc(
        Command::new(env!("CARGO_BIN_EXE_e2e-worker"))
            .args(["--server", &url, "--token", WORKER, "--wait-s", "1"])
            .args(["--name", "dashboard-worker"])
            .arg("--work-dir")
            .arg(tmp.path().join("work"))
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(tmp.path().join("worker.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    // 1,000 jobs in the store (declared, never uploaded) for the jobs page to list.
    let t = Instant::now();
    for i in 0..1000 {
        let body = json!({"name": format!("filler {i}"), "options": {}, "files": [
            {"path": "images/a.png", "size": 10, "sha256": "0".repeat(64)}]});
        let (status, _) =
            common::call("POST", &format!("{url}/v1/jobs"), CLIENT, Some(&body), None).unwrap();
        assert_eq!(status, 201);
    }
    eprintln!("1,000 jobs created in {:.1} s", t.elapsed().as_secs_f64());

    // A 1 M-face mesh (a wavy 708 × 708 grid) for the viewer's large-mesh check.
    let big = tmp.path().join("big.glb");
    std::fs::write(
        &big,
        comvs_worker::export::gltf::to_glb(&grid(708), Some([0.0, 0.0, 1.0])),
    )
    .unwrap();

    // A capture with a truncated image, for the per-file validation problems.
    let bad = comvs_core::testing::copy_capture(&comvs_core::testing::sample());
    let broken = bad.path().join("images/0008.png");
    let bytes = std::fs::read(&broken).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() / 2]).unwrap();

    let shots = std::env::var_os("COMVS_DASHBOARD_SHOTS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| tmp.path().join("shots"));
    std::fs::create_dir_all(&shots).unwrap();
    let script = comvs_core::testing::repo_root().join("tests/dashboard/dashboard.mjs");
    let out = Command::new("node")
        .arg(script)
        .arg(&packages)
        .arg(&url)
        .args([CLIENT, WORKER])
        .arg(comvs_core::testing::sample())
        .arg(&shots)
        .arg(&big)
        .arg(bad.path())
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node");
    let r: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "browser script output:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let log = std::fs::read_to_string(tmp.path().join("worker.log")).unwrap_or_default();
    assert!(
        out.status.success(),
        "{}\nworker log:\n{log}",
        serde_json::to_string_pretty(&r).unwrap()
    );
    eprintln!("{}", serde_json::to_string_pretty(&r).unwrap());

    // Sign-in: the token is kept for the tab only, never in a cookie or a URL; the pages
    // carry a strict CSP.
    let text = |k: &str| r[k].as_str().unwrap_or_default().to_owned();
    assert!(text("worker_token_error").contains("worker token"), "{r}");
    assert!(text("unknown_token_error").contains("unknown token"), "{r}");
    assert_eq!(r["token_storage"], json!({"session": true, "cookies": ""}));
    assert_eq!(r["token_in_urls"], false);
    assert!(
        text("csp").contains("script-src 'self'") && text("csp").contains("default-src 'none'")
    );
    assert_eq!(r["page_errors"], json!([]), "{r}");
    assert_eq!(r["sha256_fallback_mismatches"], json!([]), "{r}");

    // The jobs page lists a page of the 1,000 jobs, quickly.
    assert_eq!(r["jobs_rows"], 50);
    let paint = r["jobs_first_paint_ms"].as_f64().unwrap();
    assert!(paint < 5000.0, "first paint {paint} ms");

    // Upload → succeeded, with the progress seen moving on the page.
    assert_eq!(r["final_state"], "succeeded", "{r}\nworker log:\n{log}");
    let seen = r["seen"].as_array().unwrap();
    let progress: Vec<f64> = seen.iter().filter_map(|s| s["progress"].as_f64()).collect();
    let distinct: std::collections::BTreeSet<u64> = progress.iter().map(|p| *p as u64).collect();
    assert!(distinct.len() >= 3, "progress did not move: {seen:?}");
    assert!(seen.iter().any(|s| s["state"] == "running"), "{seen:?}");

    // Detail: metrics tables, outputs, log, timeline; the viewer drew the mesh.
    assert!(r["metrics_tables"].as_u64().unwrap() >= 3, "{r}");
    let outputs: Vec<&str> = r["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for o in ["mesh.glb", "mesh.ply", "metrics.json", "log.txt"] {
        assert!(outputs.contains(&o), "{outputs:?}");
    }
    assert!(r["log_lines"].as_u64().unwrap() >= 3);
    assert!(text("timeline").contains("mvs") && text("timeline").contains("mesh"));
    assert!(text("mesh_stats").contains("faces"), "{r}");
    let drawn = r["canvas"]["drawn_fraction"].as_f64().unwrap();
    assert!(drawn > 0.01, "the viewer canvas is blank: {r}");
    assert_eq!(r["orbit_changed_picture"], true);
    let on_screen = r["mesh_on_screen_ms"].as_f64().unwrap();
    assert!(on_screen < 10_000.0, "mesh on screen after {on_screen} ms");

    // The second job was canceled from the jobs page; the worker is listed; a revoked token
    // leads back to sign-in with the reason.
    assert_eq!(r["second_canceled"], true);
    assert!(text("workers_text").contains("dashboard-worker"), "{r}");
    assert!(text("bad_token_error").contains("unknown token"), "{r}");
    // The broken capture's upload ends in the server's validation problem, naming the file.
    assert!(
        text("invalid_upload_error").contains("images/0008.png"),
        "{r}"
    );

    // The 1 M-face mesh opens and redraws.
    let large = &r["large_mesh"];
    assert_eq!(large["faces"], 2 * 707 * 707, "{large}");
    assert!(large["drawn_fraction"].as_f64().unwrap() > 0.05, "{large}");
    println!(
        "dashboard: jobs page first paint {paint:.0} ms with 1,000 jobs; mesh on screen \
         {on_screen:.0} ms after opening the job; viewer drew {:.0} % of its canvas; \
         {} faces parsed and uploaded in {:.0} ms, first frame {:.0} ms, then {:.0} ms a frame \
         ({:.0} ms while the view moves)",
        100.0 * drawn,
        large["faces"],
        large["load_ms"].as_f64().unwrap(),
        large["first_frame_ms"].as_f64().unwrap(),
        large["frame_ms"].as_f64().unwrap(),
        large["moving_frame_ms"].as_f64().unwrap(),
    );
}

/// An n × n vertex grid over [-1, 1]², gently waved, coloured by position: 2 (n − 1)² faces.
fn grid(n: u32) -> comvs_core::data::Mesh {
    let mut m = comvs_core::data::Mesh::default();
    for y in 0..n {
        for x in 0..n {
            let (u, v) = (x as f32 / (n - 1) as f32, y as f32 / (n - 1) as f32);
            let z = 0.1 * ((u * 12.0).sin() + (v * 9.0).cos());
            m.positions.push([2.0 * u - 1.0, 2.0 * v - 1.0, z]);
            m.colors.push([(255.0 * u) as u8, 120, (255.0 * v) as u8]);
        }
    }
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let i = y * n + x;
            m.triangles.push([i, i + 1, i + n + 1]);
            m.triangles.push([i, i + n + 1, i + n]);
        }
    }
    m.compute_normals();
    m
}
