#!/usr/bin/env bash
# Starts a local S3-compatible server for the tests that keep their files in an object store
# and prints the variables that point them at it: `eval "$(bash scripts/test-s3.sh)"`.
# The server is moto's (PyPI `moto[server]`, pinned): the S3 API of boto's test suite, the
# core of LocalStack, which object_store's own CI tests against. It keeps objects in memory,
# so it is a throwaway store. PORT (default 9010) picks its port.
set -euo pipefail
port=${PORT:-9010}
bucket=comvs-test
version=5.2.7
venv="${TMPDIR:-/tmp}/comvs-moto-$version"
if [[ ! -x "$venv/bin/moto_server" ]]; then
  python3 -m venv "$venv" >&2
  "$venv/bin/pip" install --quiet "moto[server]==$version" >&2
fi
if ! curl -s -o /dev/null "http://127.0.0.1:$port/"; then
  nohup "$venv/bin/moto_server" -H 127.0.0.1 -p "$port" >"${TMPDIR:-/tmp}/moto-server.log" 2>&1 &
  for _ in $(seq 100); do
    curl -s -o /dev/null "http://127.0.0.1:$port/" && break
    sleep 0.2
  done
fi
# Path-style bucket creation; moto takes unsigned requests.
curl -s -o /dev/null -X PUT "http://127.0.0.1:$port/$bucket"
cat <<VARS
export COMVS_TEST_S3=s3://$bucket
export AWS_ENDPOINT_URL=http://127.0.0.1:$port
export AWS_ACCESS_KEY_ID=comvs-test
export AWS_SECRET_ACCESS_KEY=comvs-test
export AWS_REGION=us-east-1
VARS
