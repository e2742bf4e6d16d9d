-- The job store: jobs with their lease, declared input files, artifacts, workers, tokens.
-- Times are Unix milliseconds. One active lease per job lives on the job row, so handing a
-- job out and fencing a stale worker are single-row compare-and-set updates.

CREATE TABLE jobs (
    id               TEXT PRIMARY KEY,
    name             TEXT,
    state            TEXT NOT NULL CHECK (state IN
                       ('uploading', 'queued', 'running', 'succeeded', 'failed', 'canceled')),
    options          TEXT NOT NULL,          -- JSON object
    idempotency_key  TEXT UNIQUE,
    request_hash     TEXT NOT NULL,          -- SHA-256 of the create request, for idempotency
    stage            TEXT,
    progress         REAL NOT NULL DEFAULT 0,
    message          TEXT,
    attempt          INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL,
    not_before       INTEGER NOT NULL DEFAULT 0,   -- retry backoff: not leased before this
    error_code       TEXT,
    error_message    TEXT,
    checkpoint_stage TEXT,
    metrics          TEXT,                   -- JSON
    lease_id         TEXT,
    lease_worker     TEXT,
    lease_expires_at INTEGER,
    created_at       INTEGER NOT NULL,
    updated_at       INTEGER NOT NULL,
    queued_at        INTEGER,
    started_at       INTEGER,
    finished_at      INTEGER
);

CREATE INDEX jobs_by_queue ON jobs (state, queued_at);
CREATE INDEX jobs_by_created ON jobs (created_at, id);
CREATE INDEX jobs_by_lease ON jobs (lease_id);

CREATE TABLE job_files (
    job_id   TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    path     TEXT NOT NULL,
    size     INTEGER NOT NULL,
    sha256   TEXT NOT NULL,
    received INTEGER NOT NULL DEFAULT 0,     -- bytes on disk when the last upload request ended
    complete INTEGER NOT NULL DEFAULT 0,     -- all bytes received and the checksum verified
    PRIMARY KEY (job_id, path)
);

-- Files workers uploaded: plain uploads, then outputs or stage checkpoints once named so.
CREATE TABLE artifacts (
    job_id     TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    path       TEXT NOT NULL,
    size       INTEGER NOT NULL,
    sha256     TEXT NOT NULL,
    kind       TEXT NOT NULL DEFAULT 'upload' CHECK (kind IN ('upload', 'output', 'checkpoint')),
    created_at INTEGER NOT NULL,
    PRIMARY KEY (job_id, path)
);

CREATE TABLE workers (
    id            TEXT PRIMARY KEY,
    name          TEXT NOT NULL,
    version       TEXT,
    gpu           TEXT,
    registered_at INTEGER NOT NULL,
    last_seen_at  INTEGER NOT NULL
);

-- Bearer tokens, stored as SHA-256 hashes only.
CREATE TABLE tokens (
    hash       TEXT PRIMARY KEY,
    scope      TEXT NOT NULL CHECK (scope IN ('client', 'worker')),
    name       TEXT,
    created_at INTEGER NOT NULL
);

-- What happened to each job, served as its log.
CREATE TABLE job_events (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id  TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    at      INTEGER NOT NULL,
    message TEXT NOT NULL
);
CREATE INDEX job_events_by_job ON job_events (job_id, id);
