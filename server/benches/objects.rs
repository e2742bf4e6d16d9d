//! Artifact-store benchmark (scale-out issue): the same transfers through a server whose
//! files live in its data directory and through one whose files live in an S3-compatible
//! object store, side by side on this machine. Each moves N MiB with curl: a client's upload
//! (one request), a worker's artifact upload, and the client's download of that artifact; in
//! MB/s, with the server's peak resident memory while the bytes stream (never held whole).
//!
//! cargo bench -p comvs-server --bench objects -- [--mb 512] [--s3 s3://BUCKET]
//!
//! `--s3` defaults to `COMVS_TEST_S3` with the `AWS_*` variables
//! (`eval "$(bash scripts/test-s3.sh)"` starts moto's S3 server and prints them); without
//! either only the data-directory figures are printed. Needs `curl`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use serde_json::json;

mod common;
use common::{Pattern, TOKEN, WORKER_TOKEN, call, create_job, sha_of_pattern, with_peak_rss};

/// curl with `args`; the HTTP status it reports, checked against `expect`.
fn curl(args: &[&str], expect: &str) {
    let out = Command::new("curl")
        .args(["-s", "-w", "%{http_code}"])
        .args(args)
        .output()
        .expect("curl is needed for this benchmark");
    let code = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(code.ends_with(expect), "curl {args:?}: {code}");
}

fn report(setup: &str, what: &str, size: u64, secs: f64, peak_mib: u64) {
    println!(
        "{setup:<30} {what:<26} {:>7.0} MB/s ({secs:.2} s), server peak RSS {peak_mib} MiB",
        size as f64 / 1e6 / secs
    );
}

fn run(setup: &str, artifacts: Option<&str>, source: &Path, size: u64, sha: &str) {
    let data = tempfile::tempdir_in("/var/tmp").unwrap();
    let (mut server, url) = common::start_server(data.path(), None, artifacts);
    let pid = server.id();
    let file = source.to_str().unwrap();

    // A client's upload: one request, the whole file.
    let id = create_job(&url, size, sha);
    let target = format!("{url}/v1/jobs/{id}/files/big.bin");
    let client = format!("Authorization: Bearer {TOKEN}");
    let (secs, peak) = with_peak_rss(pid, || {
        let t = Instant::now();
        curl(
            &["-o", "/dev/null", "-T", file, "-H", &client, &target],
            "200",
        );
        t.elapsed().as_secs_f64()
    });
    report(setup, "client upload", size, secs, peak);

    // A worker's artifact upload, on a queued job without files.
    let store = format!("sqlite://{}", data.path().join("comvs.db").display());
    let job = comvs_server::testing::queue_empty_jobs(&store, 1).remove(0);
    let (st, me) = call(
        "POST",
        &format!("{url}/v1/workers"),
        WORKER_TOKEN,
        &json!({"name": "bench"}),
    );
    assert_eq!(st, 201, "{me}");
    let me = me["id"].as_str().unwrap();
    let (st, lease) = call(
        "POST",
        &format!("{url}/v1/workers/{me}/lease?wait_s=5"),
        WORKER_TOKEN,
        &json!({}),
    );
    assert_eq!(st, 200, "{lease}");
    let l = lease["lease_id"].as_str().unwrap();
    let worker = format!("Authorization: Bearer {WORKER_TOKEN}");
    let declared = format!("X-Content-Sha256: {sha}");
    let put = format!("{url}/v1/leases/{l}/artifacts/big.bin");
    let (secs, peak) = with_peak_rss(pid, || {
        let t = Instant::now();
        curl(
            &[
                "-o",
                "/dev/null",
                "-T",
                file,
                "-H",
                &worker,
                "-H",
                &declared,
                &put,
            ],
            "201",
        );
        t.elapsed().as_secs_f64()
    });
    report(setup, "worker artifact upload", size, secs, peak);
    let (st, done) = call(
        "POST",
        &format!("{url}/v1/leases/{l}/complete"),
        WORKER_TOKEN,
        &json!({"outputs": ["big.bin"]}),
    );
    assert_eq!(st, 200, "{done}");

    // The client's download of it.
    let get = format!("{url}/v1/jobs/{job}/artifacts/big.bin");
    let (secs, peak) = with_peak_rss(pid, || {
        let t = Instant::now();
        curl(&["-o", "/dev/null", "-H", &client, &get], "200");
        t.elapsed().as_secs_f64()
    });
    report(setup, "client artifact download", size, secs, peak);
    let _ = server.kill();
    let _ = server.wait();
}

fn main() {
    let mut mb = 512u64;
    let mut s3 = std::env::var(comvs_server::testing::S3_ENV)
        .ok()
        .filter(|s| !s.is_empty());
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let next = || args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--mb" => mb = next().parse().expect("--mb N"),
            "--s3" => s3 = Some(next()),
            "--bench" => {
                i += 1;
                continue;
            }
            a => panic!("unknown argument {a}"),
        }
        i += 2;
    }
    let size = mb << 20;
    let sha = sha_of_pattern(size);
    let source = tempfile::NamedTempFile::new_in("/var/tmp").unwrap();
    std::io::copy(&mut Pattern::new(size), &mut source.as_file()).unwrap();
    println!("{mb} MiB per transfer, curl on loopback");
    run("data directory", None, source.path(), size, &sha);
    match &s3 {
        Some(bucket) => {
            let prefix = format!(
                "{}/bench-{}",
                bucket.trim_end_matches('/'),
                std::process::id()
            );
            let endpoint = std::env::var("AWS_ENDPOINT_URL").unwrap_or_default();
            let name = format!("object store {endpoint}");
            run(&name, Some(&prefix), source.path(), size, &sha);
        }
        None => println!("no --s3 (or COMVS_TEST_S3): data-directory figures only"),
    }
}
