//! For tests that run on both job stores: `COMVS_TEST_POSTGRES=postgres://USER:PASS@HOST:PORT`
//! (`scripts/test-postgres.sh` starts one) moves every test server onto PostgreSQL, one
//! database per data directory; unset, they use SQLite in their data directory.

use std::path::Path;

/// The variable naming the PostgreSQL server the tests may use.
pub const ENV: &str = "COMVS_TEST_POSTGRES";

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
    // FNV-1a of the absolute path: data directories are unique temporary directories.
    let path = std::path::absolute(data).unwrap_or_else(|_| data.to_path_buf());
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in path.as_os_str().as_encoded_bytes() {
        h = (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
    }
    let name = format!("comvs_t{h:016x}");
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
