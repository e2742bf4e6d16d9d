//! Chaos soak (hardening issue, deliverable 1): jobs on the bundled sample run by three real
//! worker processes while workers are SIGKILLed at random moments (each replaced by a new
//! one), the server is SIGKILLed and restarted mid-run, and one client upload is cut off and
//! resumed. Every job must succeed exactly once, with outputs byte-identical to the same job
//! run undisturbed, and leave no stray file in the data directory.
//!
//! The pipeline is deterministic for a fixed input (MVS-only method: seeded PatchMatch,
//! deterministic fusion and meshing), so `mesh.glb` and `mesh.ply` are compared byte for
//! byte; `metrics.json` and `log.txt` hold timings and are compared by their counts.
//!
//! Short run (the default, in the tests): 3 jobs, 2 worker kills, 1 server restart. Long run:
//! `COMVS_SOAK_JOBS=20 COMVS_SOAK_KILLS=10 COMVS_SOAK_RESTARTS=2 cargo test -p
//! comvs-e2e --test chaos -- --nocapture` (`COMVS_SOAK_SEED` picks the random moments).

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use comvs_core::random::Rng;
use serde_json::{Value, json};

mod common;
use common::{Proc, call};

const CLIENT: &str = "soak-client";
const WORKER: &str = "soak-worker";
const WORKERS: usize = 3;
/// Where worker kills are aimed (None: whatever the worker is doing).
const STAGES: [Option<&str>; 5] = [
    Some("mesh"),
    None,
    Some("download"),
    Some("mvs"),
    Some("upload"),
];

fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn job_options() -> Value {
    json!({"method": "mvs-only", "max_size": 64})
}

fn start_server(data: &Path, port: u16) -> (Proc, String) {
    common::server(
        data,
        &format!("127.0.0.1:{port}"),
        (CLIENT, WORKER),
        &[
            "--lease-ttl-s",
            "3",
            "--retry-backoff-s",
            "0.2",
            "--max-attempts",
            "30",
        ],
    )
}

struct Worker {
    proc: Proc,
    work: PathBuf,
    /// Its number: `worker-{n}.log`, `work-{n}`.
    n: usize,
}

fn start_worker(url: &str, dir: &Path, n: usize) -> Worker {
    let work = dir.join(format!("work-{n}"));
    let log = std::fs::File::create(dir.join(format!("worker-{n}.log"))).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_e2e-worker"))
        .args(["--server", url, "--token", WORKER, "--wait-s", "1"])
        .args(["--name", &format!("soak-{n}")])
        .arg("--work-dir")
        .arg(&work)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    Worker {
        proc: Proc(child),
        work,
        n,
    }
}

/// The job a worker is on: the one directory in its work directory.
fn job_of(w: &Worker) -> Option<String> {
    std::fs::read_dir(&w.work)
        .ok()?
        .flatten()
        .find(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
}

/// What a worker is doing, read from its job directory (the server hears of a stage only
/// with the next heartbeat, too late for a short one): `download` until the pipeline starts
/// (its log.txt), `mvs` until the fused points exist, `mesh` until the (refined) mesh does, then
/// `upload` (outputs and completion).
fn stage_of(w: &Worker) -> Option<String> {
    let dir = w.work.join(job_of(w)?);
    let stage = if !dir.join("log.txt").exists() {
        "download"
    } else if !dir.join("work/mvs/fused.ply.vis").exists() {
        "mvs"
    } else if !dir.join("work/mesh.glb").exists() {
        "mesh"
    } else {
        "upload"
    };
    Some(stage.into())
}

fn get_json(url: &str, path: &str) -> Option<Value> {
    match call("GET", &format!("{url}{path}"), CLIENT, None, None) {
        Some((200, v)) => Some(v),
        _ => None,
    }
}

fn get_bytes(url: &str, path: &str) -> Vec<u8> {
    let mut r = common::agent()
        .get(format!("{url}{path}"))
        .header("Authorization", format!("Bearer {CLIENT}"))
        .call()
        .unwrap();
    assert_eq!(r.status(), 200, "{path}");
    let mut body = Vec::new();
    r.body_mut().as_reader().read_to_end(&mut body).unwrap();
    body
}

/// Creates a job, uploads every file and commits it. With `cut`, the first file's upload is
/// cut off half-way (the connection closed mid-body) and then resumed from the offset the
/// server reports; returns the job id and the bytes the server had kept at the cut.
fn submit(url: &str, name: &str, files: &[(String, Vec<u8>)], cut: bool) -> (String, u64) {
    let mut req = common::create_request(&job_options(), files);
    req["name"] = json!(name);
    let (status, job) = call("POST", &format!("{url}/v1/jobs"), CLIENT, Some(&req), None).unwrap();
    assert_eq!(status, 201, "{job}");
    let id = job["id"].as_str().unwrap().to_owned();
    let mut kept = 0;
    for (i, (path, bytes)) in files.iter().enumerate() {
        let file_url = format!("{url}/v1/jobs/{id}/files/{path}");
        let mut start = 0;
        if cut && i == 0 {
            kept = cut_upload(url, &id, path, bytes);
            assert!(kept > 0 && kept < bytes.len() as u64, "kept {kept}");
            start = kept as usize;
        }
        let range = format!("bytes {start}-{}/{}", bytes.len() - 1, bytes.len());
        let r = common::agent()
            .put(&file_url)
            .header("Authorization", format!("Bearer {CLIENT}"))
            .header("Content-Range", &range)
            .send(&bytes[start..])
            .unwrap();
        assert_eq!(r.status(), 200, "{path}");
    }
    let (status, body) = call(
        "POST",
        &format!("{url}/v1/jobs/{id}/commit"),
        CLIENT,
        Some(&json!({})),
        None,
    )
    .unwrap();
    assert_eq!(status, 200, "{body}");
    (id, kept)
}

/// Sends half of `bytes` as a PUT declaring all of them, then closes the connection; returns
/// the offset the server then reports (HEAD → Upload-Offset).
fn cut_upload(url: &str, id: &str, path: &str, bytes: &[u8]) -> u64 {
    let addr = url.strip_prefix("http://").unwrap();
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    let head = format!(
        "PUT /v1/jobs/{id}/files/{path} HTTP/1.1\r\nHost: {addr}\r\n\
         Authorization: Bearer {CLIENT}\r\nContent-Length: {}\r\n\r\n",
        bytes.len()
    );
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(&bytes[..bytes.len() / 2]).unwrap();
    s.flush().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    drop(s);
    // The server records what it got once it sees the connection end.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let r = common::agent()
            .head(format!("{url}/v1/jobs/{id}/files/{path}"))
            .header("Authorization", format!("Bearer {CLIENT}"))
            .call()
            .unwrap();
        let offset: u64 = r
            .headers()
            .get("upload-offset")
            .and_then(|v| v.to_str().ok()?.parse().ok())
            .unwrap_or(0);
        if offset > 0 || Instant::now() > deadline {
            return offset;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn wait_done(url: &str, id: &str, secs: u64) -> Value {
    let t = Instant::now();
    loop {
        if let Some(j) = get_json(url, &format!("/v1/jobs/{id}"))
            && matches!(
                j["state"].as_str(),
                Some("succeeded" | "failed" | "canceled")
            )
        {
            return j;
        }
        assert!(t.elapsed().as_secs() < secs, "job {id} did not finish");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn output_url(job: &Value, name: &str) -> String {
    job["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["path"] == name)
        .unwrap_or_else(|| panic!("no {name} in {job}"))["url"]
        .as_str()
        .unwrap()
        .to_owned()
}

/// The outputs compared byte for byte, and the counts from metrics.json.
fn results(url: &str, job: &Value) -> (Vec<u8>, Vec<u8>, Value) {
    let metrics: Value =
        serde_json::from_slice(&get_bytes(url, &output_url(job, "metrics.json"))).unwrap();
    let counts = json!({
        "faces": metrics["faces"],
        "vertices": metrics["vertices"],
        "points": metrics["mvs"]["points_fused"],
    });
    (
        get_bytes(url, &output_url(job, "mesh.glb")),
        get_bytes(url, &output_url(job, "mesh.ply")),
        counts,
    )
}

#[test]
fn jobs_survive_killed_workers_a_killed_server_and_a_cut_upload() {
    let jobs = env_or("COMVS_SOAK_JOBS", 3) as usize;
    let kills = env_or("COMVS_SOAK_KILLS", 2) as usize;
    let restarts = env_or("COMVS_SOAK_RESTARTS", 1) as usize;
    let mut rng = Rng::new(env_or("COMVS_SOAK_SEED", 11));
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (mut server, url) = start_server(&data, port);
    let mut workers: Vec<Worker> = (0..WORKERS)
        .map(|n| start_worker(&url, tmp.path(), n))
        .collect();
    let mut started = WORKERS;
    let files = common::sample_files();

    // The same job undisturbed: the reference outputs.
    let (reference_id, _) = submit(&url, "reference", &files, false);
    let reference_job = wait_done(&url, &reference_id, 600);
    assert_eq!(reference_job["state"], "succeeded", "{reference_job}");
    let reference = results(&url, &reference_job);

    let t0 = Instant::now();
    let mut ids = Vec::new();
    let mut kept_at_cut = 0;
    for i in 0..jobs {
        let (id, kept) = submit(&url, &format!("soak-{i}"), &files, i == 0);
        if i == 0 {
            kept_at_cut = kept;
        }
        ids.push(id);
    }

    // Chaos until every job is finished.
    let mut killed_in: BTreeMap<String, usize> = BTreeMap::new();
    let mut worker_kills = 0;
    let mut killed: BTreeSet<usize> = BTreeSet::new();
    let mut server_restarts = 0;
    let mut next_kill = Instant::now() + Duration::from_secs_f64(1.0 + 3.0 * rng.f64());
    let mut target_stage = STAGES[0];
    let mut succeeded;
    loop {
        assert!(
            t0.elapsed() < Duration::from_secs(3600),
            "the soak ran out of time"
        );
        // Between polls of the server, watch the workers closely (a stage can be short).
        let watch_until = Instant::now() + Duration::from_millis(200);
        while Instant::now() < watch_until {
            std::thread::sleep(Duration::from_millis(10));
            // A worker on a job, killed at a random moment: in a stage drawn at random (MVS
            // takes most of a job; waiting for the stage makes kills in meshing, downloads and
            // uploads happen too), or in whatever it is doing when none comes within 10 s.
            if worker_kills < kills && Instant::now() >= next_kill {
                let busy: Vec<(usize, String)> = (0..workers.len())
                    .filter_map(|w| Some((w, stage_of(&workers[w])?)))
                    .collect();
                let late = Instant::now() > next_kill + Duration::from_secs(10);
                let wanted: Vec<&(usize, String)> = busy
                    .iter()
                    .filter(|(_, s)| late || target_stage.is_none_or(|t| t == s))
                    .collect();
                if !wanted.is_empty() {
                    let (w, stage) =
                        wanted[(rng.f64() * wanted.len() as f64) as usize % wanted.len()];
                    let (w, stage) = (*w, stage.clone());
                    workers[w].proc.0.kill().unwrap(); // SIGKILL
                    workers[w].proc.0.wait().unwrap();
                    killed.insert(workers[w].n);
                    *killed_in.entry(stage).or_default() += 1;
                    worker_kills += 1;
                    workers[w] = start_worker(&url, tmp.path(), started);
                    started += 1;
                    next_kill = Instant::now() + Duration::from_secs_f64(0.5 + 3.0 * rng.f64());
                    target_stage =
                        STAGES[(rng.f64() * STAGES.len() as f64) as usize % STAGES.len()];
                }
            }
        }
        let states: Vec<Option<Value>> = ids
            .iter()
            .map(|id| get_json(&url, &format!("/v1/jobs/{id}")))
            .collect();
        if states.iter().any(Option::is_none) {
            continue; // the server is coming back
        }
        let states: Vec<Value> = states.into_iter().flatten().collect();
        let finished = states
            .iter()
            .filter(|j| {
                matches!(
                    j["state"].as_str(),
                    Some("succeeded" | "failed" | "canceled")
                )
            })
            .count();
        succeeded = states.iter().filter(|j| j["state"] == "succeeded").count();
        if finished == jobs && worker_kills >= kills && server_restarts >= restarts {
            break;
        }
        if finished == jobs {
            panic!(
                "all jobs finished after {worker_kills}/{kills} worker kills and \
                 {server_restarts}/{restarts} server restarts: make the jobs longer"
            );
        }
        // The server, when a share of the jobs is done and some are running.
        let due = (server_restarts + 1) * jobs / (restarts + 1);
        if server_restarts < restarts
            && finished >= due.min(jobs - 1)
            && states.iter().any(|j| j["state"] == "running")
        {
            server.0.kill().unwrap();
            server.0.wait().unwrap();
            std::thread::sleep(Duration::from_secs_f64(0.2 + 1.3 * rng.f64()));
            (server, _) = start_server(&data, port);
            server_restarts += 1;
        }
    }
    let elapsed = t0.elapsed();
    assert_eq!(succeeded, jobs, "not every job succeeded");

    // Byte-identical outputs, one completion per job.
    let mut attempts = Vec::new();
    for id in &ids {
        let job = get_json(&url, &format!("/v1/jobs/{id}")).unwrap();
        let got = results(&url, &job);
        assert!(got.0 == reference.0, "job {id}: mesh.glb differs");
        assert!(got.1 == reference.1, "job {id}: mesh.ply differs");
        assert_eq!(got.2, reference.2, "job {id}: counts differ");
        let log = String::from_utf8(get_bytes(&url, &format!("/v1/jobs/{id}/log"))).unwrap();
        assert_eq!(log.matches("-> succeeded").count(), 1, "{log}");
        attempts.push(job["attempt"].as_u64().unwrap());
    }
    drop(workers);
    // Completions as the workers logged them. A worker killed after the server took its
    // completion but before it logged the lease's end (a short window: the heartbeat thread
    // stops, the job directory is removed) leaves a lease taken and never ended in its log.
    let mut completions: BTreeMap<String, usize> = BTreeMap::new();
    let mut cut_short: BTreeSet<String> = BTreeSet::new();
    let mut lost = 0;
    for n in 0..started {
        let log = std::fs::File::open(tmp.path().join(format!("worker-{n}.log"))).unwrap();
        let mut open: Option<String> = None;
        for line in std::io::BufReader::new(log).lines().map_while(Result::ok) {
            let job = line
                .split("job=")
                .nth(1)
                .and_then(|j| j.split_whitespace().next())
                .map(str::to_owned);
            if line.contains("lease taken") {
                open = job;
            } else if line.contains("lease ended") {
                open = None;
                if line.contains("outcome=Succeeded")
                    && let Some(job) = job
                {
                    *completions.entry(job).or_default() += 1;
                }
                lost += line.contains("outcome=Lost") as usize;
            }
        }
        if killed.contains(&n)
            && let Some(job) = open
        {
            cut_short.insert(job);
        }
    }
    for id in &ids {
        let logged = completions.get(id).copied().unwrap_or(0);
        assert!(
            logged == 1 || (logged == 0 && cut_short.contains(id)),
            "job {id} completed {completions:?}; leases cut short by kills: {cut_short:?}"
        );
    }

    // No stray files: one directory per job; inputs as declared; no cut-off artifact uploads;
    // every output stored (in the data directory, or the object store the tests may use).
    let mut dirs: BTreeSet<String> = comvs_server::testing::stored_job_ids(&data)
        .into_iter()
        .collect();
    assert!(dirs.remove(&reference_id));
    assert_eq!(dirs, ids.iter().cloned().collect::<BTreeSet<_>>());
    let declared: BTreeSet<String> = files.iter().map(|(p, _)| p.clone()).collect();
    for id in &ids {
        let stored = comvs_server::testing::stored_files(&data, id);
        let under = |area: &str| -> BTreeSet<String> {
            stored
                .iter()
                .filter_map(|k| k.strip_prefix(area))
                .map(str::to_owned)
                .collect()
        };
        assert_eq!(under("input/"), declared, "job {id} inputs");
        let artifacts = under("artifacts/");
        assert!(
            artifacts.iter().all(|f| !f.contains(".part-")),
            "job {id}: {artifacts:?}"
        );
        for o in ["mesh.glb", "mesh.ply", "metrics.json", "log.txt"] {
            assert!(artifacts.contains(o), "job {id}: no {o} in {artifacts:?}");
        }
        let unknown: Vec<&String> = stored
            .iter()
            .filter(|k| !k.starts_with("input/") && !k.starts_with("artifacts/"))
            .collect();
        assert!(unknown.is_empty(), "job {id}: {unknown:?}");
    }
    let retries: u64 = attempts.iter().map(|a| a - 1).sum();
    println!(
        "soak: {jobs}/{jobs} jobs succeeded in {:.1} s, outputs byte-identical to the \
         undisturbed run; {worker_kills} worker SIGKILLs (by stage: {killed_in:?}), \
         {server_restarts} server SIGKILLs + restarts, 1 upload cut at {kept_at_cut} of {} \
         bytes and resumed; {retries} retried attempts (max attempt {}), {lost} leases \
         lost to fencing, 0 duplicate completions, 0 stray files",
        elapsed.as_secs_f64(),
        files[0].1.len(),
        attempts.iter().max().unwrap(),
    );
    drop(server);
}
