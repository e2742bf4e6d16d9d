-- A worker is bound to the token that registered it: lease routes check that the caller's
-- token is the one behind the lease's worker, so a worker token that learns another
-- worker's lease id cannot heartbeat, complete or fail it. Rows from before this migration
-- have no binding and must register again.
ALTER TABLE workers ADD COLUMN token_hash TEXT;
