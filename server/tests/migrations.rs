//! Migrations applied to an existing database keep its jobs: a store created by the first
//! migration only (an older server), with a job in it, opened by today's server. Runs on
//! SQLite, and on PostgreSQL with `COMVS_TEST_POSTGRES` set.

mod common;
use common::{CLIENT, TestServer};

#[test]
fn an_older_database_is_migrated_with_its_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let database = comvs_server::testing::database_for(dir.path());
    let (url, folder) = match &database {
        Some(url) => (url.clone(), "postgres"),
        None => (
            format!("sqlite://{}", dir.path().join("comvs.db").display()),
            "sqlite",
        ),
    };
    // The first migration alone, as the server that made this database knew it.
    let all = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../migrations")
        .join(folder);
    let mut files: Vec<_> = std::fs::read_dir(&all)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 2, "{files:?}");
    let old = tempfile::tempdir().unwrap();
    std::fs::copy(&files[0], old.path().join(files[0].file_name().unwrap())).unwrap();
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(async {
            use sqlx::ConnectOptions;
            sqlx::any::install_default_drivers();
            if database.is_none() {
                // Create the file.
                sqlx::sqlite::SqliteConnectOptions::new()
                    .filename(dir.path().join("comvs.db"))
                    .create_if_missing(true)
                    .connect()
                    .await
                    .unwrap();
            }
            let pool = sqlx::AnyPool::connect(&url).await.unwrap();
            sqlx::migrate::Migrator::new(old.path())
                .await
                .unwrap()
                .run(&pool)
                .await
                .unwrap();
            sqlx::query(
                "INSERT INTO jobs (id, name, state, options, request_hash, max_attempts,
                    created_at, updated_at, queued_at, finished_at, metrics)
                 VALUES ('oldjob', 'from before', 'succeeded', '{}', 'h', 3, 1, 2, 1, 2,
                    '{\"faces\": 7}')",
            )
            .execute(&pool)
            .await
            .unwrap();
            pool.close().await;
        });

    let s = TestServer::start(dir.path());
    let r = s.http().get("/v1/jobs/oldjob", CLIENT);
    assert_eq!(r.status, 200, "{}", r.text());
    let job = r.json();
    assert_eq!(job["name"], "from before", "{job}");
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["metrics"]["faces"], 7, "{job}");
    // The later migration is there too: workers register (their token binding is its column).
    let w = s.http().post(
        "/v1/workers",
        common::WORKER,
        &serde_json::json!({"name": "after"}),
    );
    assert_eq!(w.status, 201, "{}", w.text());
}
