#!/usr/bin/env bash
# Starts a local PostgreSQL (Debian's packages) for the tests that run on both job stores and
# prints its URL: `export COMVS_TEST_POSTGRES=$(bash scripts/test-postgres.sh)`. The tests
# create one database per server they start (the role may create databases) and drop none;
# this script drops those of earlier runs (comvs_t*), so a reused machine's disk does not
# fill with them. Needs root (installs and starts the system cluster).
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
if ! command -v pg_lsclusters >/dev/null; then
  apt-get install -y -qq postgresql >/dev/null
fi
read -r version cluster port status _ < <(pg_lsclusters --no-header | head -1)
if [ "$status" != "online" ]; then
  pg_ctlcluster "$version" "$cluster" start >&2
fi
for _ in $(seq 50); do
  pg_isready -q -h 127.0.0.1 -p "$port" && break
  sleep 0.2
done
su postgres -c "psql -q -p $port -tAc \"SELECT 1 FROM pg_roles WHERE rolname = 'comvs_test'\"" \
  | grep -q 1 ||
  su postgres -c "psql -q -p $port -c \"CREATE ROLE comvs_test LOGIN CREATEDB PASSWORD 'comvs_test'\"" >&2
# Databases of earlier runs: each test server's, named comvs_t<hash of its data directory>.
su postgres -c "psql -q -p $port -tAc \"SELECT datname FROM pg_database WHERE datname LIKE 'comvs\\_t%'\"" |
  while read -r name; do
    [ -n "$name" ] && su postgres -c "psql -q -p $port -c 'DROP DATABASE \"$name\" WITH (FORCE)'" >&2
  done
echo "postgres://comvs_test:comvs_test@127.0.0.1:$port"
