//! The job store: SQLite in WAL mode (the default, embedded) or PostgreSQL (several server
//! replicas on one database), both through sqlx's `Any` driver, with migrations from
//! `migrations/sqlite/` or `migrations/postgres/` applied at start-up. All SQL lives here,
//! written once with `$N` parameters (both databases take them); the few statements where
//! the dialects differ branch on [`Dialect`]. State changes go through
//! [`crate::lifecycle::next`] and are compare-and-set updates on the job's current state, so
//! concurrent requests (or replicas) cannot race a job into a state the machine does not
//! allow. `jobs` holds the job rows, views and their log, `files` the declared inputs and
//! the artifacts, `leases` the state changes and leases, `workers` workers and tokens.

use std::str::FromStr;
use std::time::Duration;

use sqlx::AnyPool;
use sqlx::any::AnyPoolOptions;

pub static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/sqlite");
pub static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations/postgres");

pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// Which database a [`Db`] speaks to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

/// The job store's connection pool.
#[derive(Debug, Clone)]
pub struct Db {
    pub pool: AnyPool,
    pub dialect: Dialect,
    /// The URL it was opened with (PostgreSQL: the listener for change notices connects to it).
    pub url: String,
}

impl Db {
    pub fn is_postgres(&self) -> bool {
        self.dialect == Dialect::Postgres
    }
}

/// Where the job store lives: `sqlite://PATH` or `postgres://USER:PASS@HOST/DB`.
pub fn dialect_of(url: &str) -> Result<Dialect, sqlx::Error> {
    if url.starts_with("sqlite:") {
        Ok(Dialect::Sqlite)
    } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        Ok(Dialect::Postgres)
    } else {
        Err(sqlx::Error::Configuration(
            format!("--database: {url:?} is neither sqlite://PATH nor postgres://…").into(),
        ))
    }
}

/// Opens the job store at `url` (a SQLite file is created if needed; a PostgreSQL database
/// must exist) and applies pending migrations.
pub async fn open_url(url: &str) -> Result<Db, sqlx::Error> {
    sqlx::any::install_default_drivers();
    let dialect = dialect_of(url)?;
    let pool = match dialect {
        Dialect::Sqlite => {
            // The file is created (and put in WAL mode, which it keeps) by one plain
            // connection first: the `Any` options cannot say "create if missing".
            use sqlx::{ConnectOptions, Connection};
            sqlx::sqlite::SqliteConnectOptions::from_str(url)?
                .create_if_missing(true)
                .journal_mode(sqlx::sqlite::SqliteJournalMode::Wal)
                .connect()
                .await?
                .close()
                .await?;
            AnyPoolOptions::new()
                .max_connections(8)
                .after_connect(|conn, _| {
                    Box::pin(async move {
                        use sqlx::Executor;
                        // WAL + NORMAL: a committed transaction survives a process crash; a
                        // power loss may lose the last ones but never corrupts the database.
                        conn.execute(
                            "PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;
                             PRAGMA busy_timeout = 10000;",
                        )
                        .await?;
                        Ok(())
                    })
                })
                .connect(url)
                .await?
        }
        Dialect::Postgres => {
            AnyPoolOptions::new()
                .max_connections(16)
                .acquire_timeout(Duration::from_secs(10))
                .connect(url)
                .await?
        }
    };
    let db = Db {
        pool,
        dialect,
        url: url.to_owned(),
    };
    match dialect {
        Dialect::Sqlite => {
            // A damaged database is refused at start-up, before it can serve wrong answers.
            let check: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
                .fetch_all(&db.pool)
                .await?;
            if check != ["ok"] {
                return Err(sqlx::Error::Protocol(format!(
                    "{url}: the SQLite integrity check failed: {}",
                    check.join("; ")
                )));
            }
            SQLITE_MIGRATOR.run(&db.pool).await?;
        }
        Dialect::Postgres => POSTGRES_MIGRATOR.run(&db.pool).await?,
    }
    Ok(db)
}

/// `sql` with its `?` parameters numbered `$1`, `$2`, … (for statements assembled piece by
/// piece; none of ours has a `?` inside a string literal).
fn numbered(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len() + 8);
    let mut n = 0;
    for c in sql.chars() {
        if c == '?' {
            n += 1;
            out += &format!("${n}");
        } else {
            out.push(c);
        }
    }
    out
}

mod files;
mod jobs;
mod leases;
mod workers;

pub use files::*;
pub use jobs::*;
pub use leases::*;
pub use workers::*;
