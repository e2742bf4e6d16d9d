//! Job-store benchmark (scale-out issue): one SQLite server, one replica on PostgreSQL and
//! two replicas on one PostgreSQL, side by side on this machine. For each: `GET /v1/jobs/{id}`
//! throughput and latency with `wrk` (with two replicas, one `wrk` on each at once, summed),
//! and the lease race — queued jobs without files drained by worker threads that speak the
//! worker protocol and do no work (lease, complete), spread over the replicas — in leases per
//! second, with a check that no job was leased twice.
//!
//! cargo bench -p comvs-server --bench stores -- --postgres postgres://USER:PASS@HOST:PORT
//!     [--jobs 1000] [--workers 8] [--seconds 10] [--connections 32]
//!
//! `--postgres` defaults to `COMVS_TEST_POSTGRES` (`scripts/test-postgres.sh` starts one);
//! without either only the SQLite figures are printed. Needs `wrk` for the request figures.

use std::collections::BTreeMap;
use std::time::Instant;

use serde_json::json;

mod common;
use common::{WORKER_TOKEN, call, wrk};

/// Drains the queue with `workers` threads spread over `urls`; (seconds, leases per job).
fn lease_race(urls: &[String], workers: usize) -> (f64, BTreeMap<String, usize>) {
    let t0 = Instant::now();
    let taken: Vec<Vec<String>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let url = &urls[w % urls.len()];
                s.spawn(move || {
                    let (st, reg) = call(
                        "POST",
                        &format!("{url}/v1/workers"),
                        WORKER_TOKEN,
                        &json!({"name": format!("bench-{w}")}),
                    );
                    assert_eq!(st, 201, "{reg}");
                    let me = reg["id"].as_str().unwrap().to_owned();
                    let mut jobs = Vec::new();
                    loop {
                        let (st, lease) = call(
                            "POST",
                            &format!("{url}/v1/workers/{me}/lease?wait_s=0"),
                            WORKER_TOKEN,
                            &json!({}),
                        );
                        if st == 204 {
                            return jobs;
                        }
                        assert_eq!(st, 200, "{lease}");
                        let lease_id = lease["lease_id"].as_str().unwrap();
                        let (st, done) = call(
                            "POST",
                            &format!("{url}/v1/leases/{lease_id}/complete"),
                            WORKER_TOKEN,
                            &json!({"outputs": []}),
                        );
                        assert_eq!(st, 200, "{done}");
                        jobs.push(lease["job_id"].as_str().unwrap().to_owned());
                    }
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let secs = t0.elapsed().as_secs_f64();
    let mut per_job = BTreeMap::new();
    for j in taken.into_iter().flatten() {
        *per_job.entry(j).or_default() += 1;
    }
    (secs, per_job)
}

struct Setup {
    name: &'static str,
    database: Option<String>,
    replicas: usize,
}

fn run(setup: &Setup, jobs: usize, workers: usize, seconds: u32, connections: u32) {
    let data = tempfile::tempdir_in("/var/tmp").unwrap();
    let database = setup.database.clone();
    let servers: Vec<_> = (0..setup.replicas)
        .map(|_| common::start_server(data.path(), database.as_deref(), None))
        .collect();
    let urls: Vec<String> = servers.iter().map(|(_, u)| u.clone()).collect();
    let id = common::create_job(&urls[0], 3, &comvs_core::checksum::sha256_hex(b"abc"));

    // GET /v1/jobs/{id}: one wrk per replica, at the same time.
    let per_replica = (connections as usize / setup.replicas).max(1) as u32;
    let results: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = urls
            .iter()
            .map(|u| {
                let target = format!("{u}/v1/jobs/{id}");
                s.spawn(move || wrk(&target, seconds, per_replica))
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    if results.iter().all(Option::is_some) {
        let rs: Vec<_> = results.into_iter().flatten().collect();
        let rps: f64 = rs.iter().map(|r| r.rps).sum();
        let p50 = rs.iter().map(|r| r.p50_ms).fold(0.0, f64::max);
        let p99 = rs.iter().map(|r| r.p99_ms).fold(0.0, f64::max);
        let errors: Vec<&str> = rs
            .iter()
            .map(|r| r.errors.as_str())
            .filter(|e| !e.is_empty())
            .collect();
        println!(
            "{:<28} GET /v1/jobs/{{id}} ({connections} connections, {seconds} s): {rps:.0} req/s, \
             p50 {p50:.2} ms, p99 {p99:.2} ms {}",
            setup.name,
            errors.join("; ")
        );
    } else {
        println!("wrk not found (apt-get install wrk): no request figures");
    }

    // The lease race.
    let url = setup
        .database
        .clone()
        .unwrap_or_else(|| format!("sqlite://{}/comvs.db", data.path().display()));
    comvs_server::testing::queue_empty_jobs(&url, jobs);
    let (secs, per_job) = lease_race(&urls, workers);
    let twice = per_job.values().filter(|n| **n > 1).count();
    assert_eq!(twice, 0, "{}: jobs leased twice", setup.name);
    assert_eq!(
        per_job.len(),
        jobs,
        "{}: not every job was leased",
        setup.name
    );
    println!(
        "{:<28} lease race: {jobs} jobs drained by {workers} workers in {secs:.2} s = {:.0} \
         leases/s (lease + complete each), 0 leased twice",
        setup.name,
        jobs as f64 / secs
    );
    for (mut p, _) in servers {
        let _ = p.kill();
        let _ = p.wait();
    }
}

fn main() {
    let mut postgres = std::env::var(comvs_server::testing::ENV).ok();
    let (mut jobs, mut workers, mut seconds, mut connections) = (1000usize, 8usize, 10u32, 32u32);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let next = || args.get(i + 1).cloned().unwrap_or_default();
        match args[i].as_str() {
            "--postgres" => postgres = Some(next()),
            "--jobs" => jobs = next().parse().expect("--jobs N"),
            "--workers" => workers = next().parse().expect("--workers N"),
            "--seconds" => seconds = next().parse().expect("--seconds N"),
            "--connections" => connections = next().parse().expect("--connections N"),
            "--bench" => {
                i += 1;
                continue;
            }
            a => panic!("unknown argument {a}"),
        }
        i += 2;
    }
    let mut setups = vec![Setup {
        name: "SQLite, 1 server",
        database: None,
        replicas: 1,
    }];
    match &postgres {
        Some(base) => {
            for (name, replicas) in [("PostgreSQL, 1 replica", 1), ("PostgreSQL, 2 replicas", 2)] {
                let dir = tempfile::tempdir().unwrap();
                setups.push(Setup {
                    name,
                    database: Some(comvs_server::testing::database_on(base, dir.path())),
                    replicas,
                });
            }
        }
        None => println!("no --postgres (or COMVS_TEST_POSTGRES): SQLite figures only"),
    }
    for s in &setups {
        run(s, jobs, workers, seconds, connections);
    }
}
