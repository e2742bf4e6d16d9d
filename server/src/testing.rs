//! For tests that run on both job stores: `COMVS_TEST_POSTGRES=postgres://USER:PASS@HOST:PORT`
//! (`scripts/test-postgres.sh` starts one) moves every test server onto PostgreSQL, one
//! database per data directory; unset, they use SQLite in their data directory. Likewise
//! `COMVS_TEST_S3=s3://BUCKET` (with the `AWS_*` variables `scripts/test-s3.sh` prints) moves
//! their files into that object store, one prefix per data directory.

use std::path::Path;

/// The variable naming the PostgreSQL server the tests may use.
pub const ENV: &str = "COMVS_TEST_POSTGRES";

/// The variable naming the bucket (`s3://BUCKET`) the tests may keep their files in.
pub const S3_ENV: &str = "COMVS_TEST_S3";

/// Whether the tests keep their files in an object store ([`S3_ENV`] set and not empty).
pub fn on_object_store() -> bool {
    std::env::var(S3_ENV).is_ok_and(|v| !v.is_empty())
}

/// The artifact store for a test server on `data`: `None` (the data directory) unless
/// [`S3_ENV`] is set, then a prefix of its own in that bucket, the same again when a server
/// is started again on the same directory.
pub fn artifacts_for(data: &Path) -> Option<String> {
    let base = std::env::var(S3_ENV).ok().filter(|s| !s.is_empty())?;
    Some(format!(
        "{}/t{:016x}",
        base.trim_end_matches('/'),
        path_hash(data)
    ))
}

/// FNV-1a of the absolute path: data directories are unique temporary directories.
fn path_hash(data: &Path) -> u64 {
    let path = std::path::absolute(data).unwrap_or_else(|_| data.to_path_buf());
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in path.as_os_str().as_encoded_bytes() {
        h = (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// The files stored for job `id` of the test server on `data`, relative to its folder
/// (`input/images/0001.png`, `artifacts/mesh.glb`; in an object store also `uploads/…`, the
/// parts of uploads in progress), sorted; wherever [`artifacts_for`] puts them.
pub fn stored_files(data: &Path, id: &str) -> Vec<String> {
    match artifacts_for(data) {
        Some(url) => on_own_runtime(async {
            let objects = crate::objects::Objects::open(&url).await?;
            objects
                .job_keys(id)
                .await
                .map_err(|e| Box::new(e) as Box<dyn std::error::Error + Send + Sync>)
        })
        .unwrap_or_else(|e| panic!("{url}: {e}")),
        None => {
            let root = data.join("jobs").join(id);
            let mut out = Vec::new();
            let mut stack = vec![root.clone()];
            while let Some(dir) = stack.pop() {
                for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                    let path = entry.path();
                    if path.is_dir() {
                        stack.push(path);
                    } else if let Ok(rel) = path.strip_prefix(&root) {
                        out.push(rel.to_string_lossy().replace('\\', "/"));
                    }
                }
            }
            out.sort();
            out
        }
    }
}

/// The jobs that have files stored for the test server on `data`, sorted.
pub fn stored_job_ids(data: &Path) -> Vec<String> {
    let mut ids = match artifacts_for(data) {
        Some(url) => on_own_runtime(async {
            let objects = crate::objects::Objects::open(&url).await?;
            objects
                .job_ids()
                .await
                .map_err(|e| Box::new(e) as Box<dyn std::error::Error + Send + Sync>)
        })
        .unwrap_or_else(|e| panic!("{url}: {e}")),
        None => std::fs::read_dir(data.join("jobs"))
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect(),
    };
    ids.sort();
    ids
}

/// The bytes of a file stored for job `id` of the test server on `data` (`rel` as in
/// [`stored_files`]); panics when there is none.
pub fn read_stored(data: &Path, id: &str, rel: &str) -> Vec<u8> {
    match artifacts_for(data) {
        Some(url) => on_own_runtime(async {
            let objects = crate::objects::Objects::open(&url).await?;
            objects
                .read_job_object(id, rel)
                .await
                .map_err(|e| Box::new(e) as Box<dyn std::error::Error + Send + Sync>)
        })
        .unwrap_or_else(|e| panic!("{url}: {rel}: {e}")),
        None => {
            let path = data.join("jobs").join(id).join(rel);
            std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        }
    }
}

/// Writes a file for job `id` of the test server on `data` (`rel` as in [`stored_files`]),
/// behind the server's back: the debris a crash leaves.
pub fn plant_file(data: &Path, id: &str, rel: &str, bytes: &[u8]) {
    match artifacts_for(data) {
        Some(url) => on_own_runtime(async {
            let objects = crate::objects::Objects::open(&url).await?;
            objects
                .put_job_object(id, rel, bytes.to_vec())
                .await
                .map_err(|e| Box::new(e) as Box<dyn std::error::Error + Send + Sync>)
        })
        .unwrap_or_else(|e| panic!("{url}: {e}")),
        None => {
            let path = data.join("jobs").join(id).join(rel);
            std::fs::create_dir_all(path.parent().expect("a file in a folder")).unwrap();
            std::fs::write(path, bytes).unwrap();
        }
    }
}

/// Whether the tests run on PostgreSQL ([`ENV`] set and not empty).
pub fn on_postgres() -> bool {
    std::env::var(ENV).is_ok_and(|v| !v.is_empty())
}

/// The store for a test server on `data`: `None` (SQLite in `data`) unless [`ENV`] is set,
/// then a PostgreSQL database of its own, created on first use and the same when a server is
/// started again on the same directory (restart tests keep their jobs).
pub fn database_for(data: &Path) -> Option<String> {
    let base = std::env::var(ENV).ok().filter(|s| !s.is_empty())?;
    Some(database_on(&base, data))
}

/// [`database_for`] on the PostgreSQL server `base` (`postgres://USER:PASS@HOST:PORT`).
pub fn database_on(base: &str, data: &Path) -> String {
    let base = base.trim_end_matches('/').to_owned();
    let name = format!("comvs_t{:016x}", path_hash(data));
    let admin = format!("{base}/postgres");
    if let Err(e) = on_own_runtime(create_database(&admin, &name)) {
        panic!("cannot create database {name} on {base}: {e}");
    }
    format!("{base}/{name}")
}

async fn create_database(admin: &str, name: &str) -> Result<(), sqlx::Error> {
    use sqlx::Connection;
    let mut c = sqlx::postgres::PgConnection::connect(admin).await?;
    let exists: Option<i32> = sqlx::query_scalar("SELECT 1 FROM pg_database WHERE datname = $1")
        .bind(name)
        .fetch_optional(&mut c)
        .await?;
    if exists.is_none() {
        sqlx::query(&format!("CREATE DATABASE \"{name}\""))
            .execute(&mut c)
            .await?;
    }
    c.close().await
}

/// Puts `n` queued jobs without files into the store at `url` (lease-throughput tests and
/// benchmarks: workers that speak the protocol and do no work take them); returns their ids.
pub fn queue_empty_jobs(url: &str, n: usize) -> Vec<String> {
    let run = async {
        let db = crate::store::open_url(url).await?;
        let options = comvs_core::wire::api::JobOptions::default();
        let mut ids = Vec::with_capacity(n);
        for _ in 0..n {
            let id = crate::api::random_id("", 16);
            crate::store::insert_job(
                &db,
                &crate::store::NewJob {
                    id: &id,
                    name: Some("empty"),
                    options: &options,
                    files: &[],
                    max_attempts: 3,
                    idempotency_key: None,
                    request_hash: "",
                },
            )
            .await?;
            crate::store::transition(
                &db,
                &id,
                crate::lifecycle::Event::Commit,
                None,
                crate::store::Changes::default(),
                "queued (test job without files)",
            )
            .await
            .map_err(|e| sqlx::Error::Protocol(e.to_string()))?;
            ids.push(id);
        }
        db.pool.close().await;
        Ok::<_, sqlx::Error>(ids)
    };
    on_own_runtime(run).unwrap_or_else(|e| panic!("{url}: cannot queue jobs: {e}"))
}

/// Runs `work` to completion on a runtime of its own, on a thread of its own: callers may be
/// inside a runtime already.
fn on_own_runtime<T: Send>(work: impl std::future::Future<Output = T> + Send) -> T {
    std::thread::scope(|s| {
        s.spawn(|| {
            tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("tokio runtime")
                .block_on(work)
        })
        .join()
        .expect("store thread")
    })
}

/// The URL a `comvs-server` process started with `--listen …` prints as its first line
/// (`listening on URL`); panics with what it printed instead when it did not start.
pub fn listening_url(server: &mut std::process::Child) -> String {
    use std::io::BufRead;
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().expect("stdout piped"))
        .read_line(&mut line)
        .expect("server stdout");
    line.trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("the server did not start: {line:?}"))
        .to_owned()
}
