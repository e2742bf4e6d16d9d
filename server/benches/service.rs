//! Service benchmark on loopback: upload throughput and server memory while a large file
//! streams, and `GET /v1/jobs/{id}` throughput and latency (with `wrk`) alone and while
//! uploads stream.
//!
//! cargo bench -p comvs-server --bench service -- [--upload-mb 1024] [--seconds 10]
//!     [--connections 32]
//!
//! Needs `curl` for the uploads, `wrk` (Debian: `apt-get install wrk`) for the request
//! throughput and `oha` (`cargo install oha`) for latency at a fixed request rate.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

mod common;
use common::{Pattern, TOKEN, agent, create_job, rss_kb, sha_of_pattern, with_peak_rss, wrk};
/// Uploads `file` (of `size` bytes) as a new job's file with curl, the load tool for
/// uploads (it streams from the page cache and costs the machine little); returns seconds.
fn upload(url: &str, file: &std::path::Path, size: u64, sha: &str) -> f64 {
    let id = create_job(url, size, sha);
    let out = Command::new("curl")
        .args([
            "-s",
            "-o",
            "/dev/null",
            "-w",
            "%{http_code} %{time_total}",
            "-T",
        ])
        .arg(file)
        .args(["-H", &format!("Authorization: Bearer {TOKEN}")])
        .arg(format!("{url}/v1/jobs/{id}/files/big.bin"))
        .output()
        .expect("curl is needed for the upload figures");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let (code, secs) = text.split_once(' ').expect("curl -w output");
    assert_eq!(code, "200", "upload failed: {text}");
    // Free the disk for the next round.
    let _ = agent()
        .delete(format!("{url}/v1/jobs/{id}"))
        .header("Authorization", format!("Bearer {TOKEN}"))
        .call();
    secs.parse().unwrap()
}

/// The rate the latency target is stated at.
const RATE: u32 = 5000;

/// `oha` at a fixed request rate (latency measured against the schedule, so a stall counts
/// for every request it delays): a summary line, or None without oha.
fn fixed_rate(target: &str, seconds: u32) -> Option<String> {
    let out = Command::new("oha")
        .args(["--no-tui", "--output-format", "json", "-c", "16"])
        .args(["-q", &RATE.to_string(), "-z", &format!("{seconds}s")])
        .args(["-H", &format!("Authorization: Bearer {TOKEN}")])
        .arg(target)
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    let s = &v["summary"];
    let p = &v["latencyPercentiles"];
    let ms = |x: &serde_json::Value| x.as_f64().unwrap_or(f64::NAN) * 1000.0;
    Some(format!(
        "{:.0} req/s done, p50 {:.2} ms, p99 {:.2} ms, slowest {:.1} ms, success rate {}",
        s["requestsPerSec"].as_f64().unwrap_or(f64::NAN),
        ms(&p["p50"]),
        ms(&p["p99"]),
        ms(&s["slowest"]),
        s["successRate"]
    ))
}

fn print_fixed_rate(what: &str, target: &str, seconds: u32) {
    match fixed_rate(target, seconds) {
        Some(f) => println!("GET /v1/jobs/{{id}} at a fixed {RATE} req/s {what}: {f}"),
        None => println!("oha not found (cargo install oha): no fixed-rate latency figures"),
    }
}

fn main() {
    let mut upload_mb = 1024u64;
    let mut seconds = 10u32;
    let mut connections = 32u32;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let next = |i: usize| args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--upload-mb" => upload_mb = next(i).parse().expect("--upload-mb N"),
            "--seconds" => seconds = next(i).parse().expect("--seconds N"),
            "--connections" => connections = next(i).parse().expect("--connections N"),
            "--bench" => {
                i += 1;
                continue;
            }
            a => panic!("unknown argument {a}"),
        }
        i += 2;
    }
    let size = upload_mb << 20;
    let data = tempfile::tempdir_in("/var/tmp").unwrap();
    let (mut server, url) = common::start_server(data.path(), None, None);
    let pid = server.id();
    println!(
        "server {url} (pid {pid}), data in {}",
        data.path().display()
    );

    let sha = sha_of_pattern(size);
    let source_file = tempfile::NamedTempFile::new_in("/var/tmp").unwrap();
    std::io::copy(&mut Pattern::new(size), &mut source_file.as_file()).unwrap();
    let source = source_file.path().to_path_buf();
    let small = create_job(&url, 3, &comvs_core::checksum::sha256_hex(b"abc"));
    let target = format!("{url}/v1/jobs/{small}");

    // 1. Upload alone, sampling the server's memory.
    let rss0 = rss_kb(pid);
    let (secs, peak_mib) = with_peak_rss(pid, || upload(&url, &source, size, &sha));
    println!(
        "upload {upload_mb} MiB alone: {secs:.2} s = {:.0} MB/s; server RSS {} MiB before, peak {} MiB during",
        size as f64 / 1e6 / secs,
        rss0 / 1024,
        peak_mib
    );

    // 2. GET /v1/jobs/{id} alone.
    match wrk(&target, seconds, connections) {
        Some(r) => println!(
            "GET /v1/jobs/{{id}} alone ({connections} connections, {seconds} s): {:.0} req/s, p50 {:.2} ms, p99 {:.2} ms {}",
            r.rps, r.p50_ms, r.p99_ms, r.errors
        ),
        None => {
            println!("wrk not found: install it (apt-get install wrk) for the request figures");
            let _ = server.kill();
            let _ = server.wait();
            return;
        }
    }

    print_fixed_rate("alone", &target, seconds);

    // 3. GET while uploads stream back to back.
    let stop = Arc::new(AtomicBool::new(false));
    let uploaded = Arc::new(AtomicU64::new(0));
    let uploader = {
        let (stop, uploaded, url, sha) = (stop.clone(), uploaded.clone(), url.clone(), sha.clone());
        let source = source.clone();
        std::thread::spawn(move || {
            let mut secs = 0.0;
            while !stop.load(Ordering::Relaxed) {
                secs += upload(&url, &source, size, &sha);
                uploaded.fetch_add(size, Ordering::Relaxed);
            }
            secs
        })
    };
    std::thread::sleep(Duration::from_millis(300));
    let r = wrk(&target, seconds, connections).unwrap();
    let fixed = fixed_rate(&target, seconds);
    stop.store(true, Ordering::Relaxed);
    let up_secs = uploader.join().unwrap();
    println!(
        "GET /v1/jobs/{{id}} while uploading: {:.0} req/s, p50 {:.2} ms, p99 {:.2} ms {}; uploads meanwhile {:.0} MB/s",
        r.rps,
        r.p50_ms,
        r.p99_ms,
        r.errors,
        uploaded.load(Ordering::Relaxed) as f64 / 1e6 / up_secs
    );
    if let Some(f) = fixed {
        println!("GET /v1/jobs/{{id}} at a fixed {RATE} req/s while uploading: {f}");
    }
    println!("server RSS after: {} MiB", rss_kb(pid) / 1024);
    let _ = server.kill();
    let _ = server.wait();
}
