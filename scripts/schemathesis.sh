#!/usr/bin/env bash
# Schema-fuzz the comvs-server HTTP API with Schemathesis (https://schemathesis.readthedocs.io),
# against openapi.yaml, with every check and all phases (examples, coverage, fuzzing, stateful).
#
# Usage: scripts/schemathesis.sh [SERVER_BINARY]      (default: target/debug/comvs-server)
#
# Starts SERVER_BINARY on a temporary data directory and a free port, seeds a few real jobs,
# a worker and leases (so that /{id} routes reach more than 404), then runs Schemathesis once
# per token scope, selecting operations by the `security` the spec declares for them: the
# client token on the clientToken operations (/v1/jobs…), the worker token on the workerToken
# ones (/v1/workers…, /v1/leases…), no token on the public ones (/healthz, /metrics…).
# Prints the number of test cases and exits non-zero when any check failed or errored.
#
# Environment:
#   SCHEMATHESIS     the `st` executable to use (default: a venv under ${TMPDIR:-/tmp} with
#                    schemathesis==$ST_VERSION, installed from PyPI on first use)
#   ST_MAX_EXAMPLES  Schemathesis --max-examples, test cases per operation (default 20)
#   ST_SEED          random seed (default: random; printed by schemathesis)
#   ST_FIXTURES      1 (default) seeds jobs/worker/leases from samples/bunny-small; 0 does not
#   ST_REPORT_DIR    where the JUnit and HAR reports go (default ${TMPDIR:-/tmp}/comvs-schemathesis-reports)
#   ST_SPEC          the OpenAPI document to test against (default: openapi.yaml of this checkout)
#   ST_EXTRA_ARGS    more `st run` arguments, e.g. "--phases fuzzing --exclude-checks positive_data_acceptance"
set -euo pipefail
ST_VERSION=4.32.5

root="$(cd "$(dirname "$0")/.." && pwd)"
server="${1:-$root/target/debug/comvs-server}"
if [[ ! -x "$server" ]]; then
    echo "schemathesis.sh: no server binary at $server (build it: cargo build -p comvs-server)" >&2
    exit 2
fi
spec="${ST_SPEC:-$root/openapi.yaml}"
spec="$(cd "$(dirname "$spec")" && pwd)/$(basename "$spec")"
max_examples="${ST_MAX_EXAMPLES:-20}"
tmp="${TMPDIR:-/tmp}"
report_dir="${ST_REPORT_DIR:-$tmp/comvs-schemathesis-reports}"

if [[ -n "${SCHEMATHESIS:-}" ]]; then
    st="$SCHEMATHESIS"
else
    venv="$tmp/comvs-schemathesis-$ST_VERSION"
    if [[ ! -x "$venv/bin/st" ]]; then
        python3 -m venv "$venv"
        "$venv/bin/pip" install --quiet "schemathesis==$ST_VERSION"
    fi
    st="$venv/bin/st"
fi
have="$("$st" --version 2>/dev/null | awk '{print $NF}')"
if [[ "$have" != "$ST_VERSION" ]]; then
    echo "schemathesis.sh: warning: $st is version ${have:-?}, this script was written for $ST_VERSION" >&2
fi

work="$(mktemp -d "$tmp/comvs-schemathesis.XXXXXX")"
server_pid=""
cleanup() {
    if [[ -n "$server_pid" ]]; then
        kill "$server_pid" 2>/dev/null || true
        wait "$server_pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

client_token="ct-$(python3 -c 'import secrets; print(secrets.token_hex(16))')"
worker_token="wt-$(python3 -c 'import secrets; print(secrets.token_hex(16))')"
server_args=(--data "$work/data" --listen 127.0.0.1:0 --lease-ttl-s 3600
    --client-token "$client_token" --worker-token "$worker_token")
# Schemathesis sends unknown tokens on purpose (ignored_auth): do not lock 127.0.0.1 out.
if "$server" --help 2>/dev/null | grep -q -- --auth-failures-per-minute; then
    server_args+=(--auth-failures-per-minute 0)
fi
"$server" "${server_args[@]}" >"$work/server.log" 2>&1 &
server_pid=$!
url=""
for _ in $(seq 100); do
    url="$(grep -o 'listening on http://[^ ]*' "$work/server.log" | head -n1 | cut -d' ' -f3 || true)"
    [[ -n "$url" ]] && break
    if ! kill -0 "$server_pid" 2>/dev/null; then break; fi
    sleep 0.1
done
if [[ -z "$url" ]]; then
    echo "schemathesis.sh: the server did not start:" >&2
    cat "$work/server.log" >&2
    exit 2
fi
echo "server $server at $url (data $work/data)"

# Seeds real resources and prints a schemathesis.toml whose dictionaries hand their ids to the
# path parameters part of the time (the rest stays generated).
cat >"$work/fixtures.py" <<'PY'
import hashlib, json, os, sys, urllib.error, urllib.request

scope, base, ct, wt, capture = sys.argv[1:6]

def call(method, path, token, body=None, raw=None, headers=None):
    h = {"Authorization": "Bearer " + token}
    data = None
    if body is not None:
        data, h["Content-Type"] = json.dumps(body).encode(), "application/json"
    if raw is not None:
        data, h["Content-Type"] = raw, "application/octet-stream"
    h.update(headers or {})
    req = urllib.request.Request(base + path, data=data, method=method, headers=h)
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            text = resp.read()
            return json.loads(text) if text and resp.headers.get_content_type() == "application/json" else None
    except urllib.error.HTTPError as e:
        sys.exit(f"fixture {method} {path}: {e.code} {e.read()[:300]!r}")

def sha(b):
    return hashlib.sha256(b).hexdigest()

files = []
for d, _, names in os.walk(capture):
    for n in sorted(names):
        p = os.path.join(d, n)
        files.append((os.path.relpath(p, capture).replace(os.sep, "/"), open(p, "rb").read()))
capture_spec = [{"path": p, "size": len(b), "sha256": sha(b)} for p, b in files]

def uploading_job(name):
    job = call("POST", "/v1/jobs", ct, {"name": name, "files": [
        {"path": "images/0001.png", "size": 10, "sha256": sha(b"0123456789")},
        {"path": "b.txt", "size": 4, "sha256": sha(b"abcd")}]})
    call("PUT", f"/v1/jobs/{job['id']}/files/images/0001.png", ct, raw=b"01234")
    return job["id"]

def committed_job(name):
    job = call("POST", "/v1/jobs", ct, {"name": name, "files": capture_spec})
    for p, b in files:
        call("PUT", f"/v1/jobs/{job['id']}/files/{p}", ct, raw=b)
    call("POST", f"/v1/jobs/{job['id']}/commit", ct)
    return job["id"]

def lease_all(worker, job_ids):
    """Lease until every job of job_ids runs (other queued jobs get leased and left running)."""
    leases = {}
    while len(leases) < len(job_ids):
        lease = call("POST", f"/v1/workers/{worker}/lease?wait_s=0", wt)
        if lease is None:
            sys.exit("fixture: the queue ran dry before the fixture jobs were leased")
        if lease["job_id"] in job_ids:
            leases[lease["job_id"]] = lease["lease_id"]
    return [leases[j] for j in job_ids]

art = b"hello artifact\n"
def put_artifact(lease, path):
    call("PUT", f"/v1/leases/{lease}/artifacts/{path}", wt, raw=art, headers={"X-Content-Sha256": sha(art)})

worker = call("POST", "/v1/workers", wt, {"name": "fixture", "version": "0", "gpu": None})["id"]

def toml_list(v):
    return "[" + ", ".join(json.dumps(x) for x in v) + "]"

def dictionaries(**d):
    return "\n".join(f"[dictionaries.{k}]\nvalues = {toml_list(v)}\n" for k, v in d.items())

def bindings(params):
    """{"path.id": ("dict", 0.6)} -> TOML key/value pairs binding parameters to dictionaries"""
    return [f'"{k}" = {{ dictionary = "{d}", probability = {p} }}' for k, (d, p) in params.items()]

def parameters(**params):
    return "[parameters]\n" + "\n".join(bindings({k.replace("__", "."): v for k, v in params.items()})) + "\n"

def operation(ids, extra="", **params):
    binds = bindings({k.replace("__", "."): v for k, v in params.items()})
    return f"[[operations]]\ninclude-operation-id = {toml_list(ids)}\n{extra}parameters = {{ {', '.join(binds)} }}\n"

if scope == "client":
    uploading = uploading_job("uploading")
    canceled = uploading_job("canceled")
    call("POST", f"/v1/jobs/{canceled}/cancel", ct)
    succeeded, running, queued = committed_job("succeeded"), committed_job("running"), committed_job("queued")
    done, run = lease_all(worker, [succeeded, running])
    put_artifact(done, "out/result.txt")
    call("POST", f"/v1/leases/{done}/complete", wt, {"outputs": ["out/result.txt"], "metrics": {"psnr": 30.5}})
    put_artifact(run, "ckpt/state.bin")
    call("POST", f"/v1/leases/{run}/checkpoint", wt, {"stage": "sfm", "files": ["ckpt/state.bin"]})
    doomed = [uploading_job("delete-me-1"), uploading_job("delete-me-2")]
    print(dictionaries(
        job_ids=[uploading, canceled, succeeded, running, queued],
        finished_job_ids=[canceled, succeeded],
        doomed_job_ids=doomed,
        succeeded_job_ids=[succeeded],
        output_paths=["out/result.txt"],
        job_paths=["images/0001.png", "b.txt", "out/result.txt", "sparse/0/cameras.txt"]))
    print(parameters(path__id=("job_ids", 0.6), path__path=("job_paths", 0.5)))
    # DELETE gets jobs of its own (not the ids other responses revealed) so that the others
    # keep theirs until the stateful phase; the job event stream gets finished jobs.
    own = "".join(f"phases.{p}.extra-data-sources.responses = false\n" for p in ("examples", "coverage", "fuzzing"))
    print(operation(["deleteJob"], own, path__id=("doomed_job_ids", 0.6)))
    print(operation(["downloadArtifact"], path__id=("succeeded_job_ids", 0.7), path__path=("output_paths", 0.7)))
    print(operation(["jobEvents"], path__id=("finished_job_ids", 0.6)))
else:
    jobs = [committed_job(f"lease{i}") for i in range(4)]
    leases = lease_all(worker, jobs)
    for lease in leases:
        put_artifact(lease, "ckpt/state.bin")
        call("POST", f"/v1/leases/{lease}/checkpoint", wt, {"stage": "sfm", "files": ["ckpt/state.bin"]})
    print(dictionaries(
        worker_ids=[worker],
        lease_ids=leases[:2],
        ending_lease_ids=leases[2:],
        input_paths=["sparse/0/cameras.txt", "images/0004.png"],
        artifact_paths=["ckpt/state.bin"]))
    print(parameters(path__id=("worker_ids", 0.6), path__lease=("lease_ids", 0.6)))
    # complete and fail end a lease: they get leases of their own.
    print(operation(["completeJob", "failJob"], path__lease=("ending_lease_ids", 0.6)))
    print(operation(["fetchInput"], path__path=("input_paths", 0.7)))
    print(operation(["fetchArtifact", "uploadArtifact"], path__path=("artifact_paths", 0.5)))
PY

# A registered worker's lease request long-polls for wait_s (default 30 s, at most 60 s) when
# the queue is empty: keep it at most 1 s, leaving wait_s values that are not numbers alone.
mkdir -p "$work/hooks"
cat >"$work/hooks/comvs_st_hooks.py" <<'PY'
import schemathesis

@schemathesis.hook
def before_call(context, case, kwargs):
    if case.operation.path != "/v1/workers/{id}/lease":
        return
    query = dict(case.query or {})
    value = query.get("wait_s")
    try:
        short = value is not None and not isinstance(value, bool) and float(value) <= 1
    except (TypeError, ValueError):
        return
    if not short:
        query["wait_s"] = 0
        case.query = query
PY

mkdir -p "$report_dir"
report_dir="$(cd "$report_dir" && pwd)"
failed=0
total=0
summary=""
run_scope() { # scope token selection [phases]
    local scope=$1 token=$2 selection=$3 phases=${4:-examples,coverage,fuzzing,stateful}
    local config="$work/$1.toml" out="$work/$1.out" rc=0
    # No cache directory in the checkout; an event stream of a job that is not finished (or
    # of every job) stays open, so only its first event is read.
    printf '[cache]\nenabled = false\n\n[[operations]]\ninclude-path-regex = "/events$"\nmax-stream-events = 1\n\n' >"$config"
    if [[ "${ST_FIXTURES:-1}" == 1 && $scope != public ]]; then
        python3 "$work/fixtures.py" "$scope" "$url" "$client_token" "$worker_token" \
            "$root/samples/bunny-small" >>"$config"
    fi
    local auth_args=()
    [[ -n "$token" ]] && auth_args=(-H "Authorization: Bearer $token")
    local seed_args=()
    [[ -n "${ST_SEED:-}" ]] && seed_args=(--seed "$ST_SEED")
    echo "== $scope operations ($selection), max-examples $max_examples"
    # shellcheck disable=SC2086
    (cd "$work" && PYTHONPATH="$work/hooks${PYTHONPATH:+:$PYTHONPATH}" SCHEMATHESIS_HOOKS=comvs_st_hooks \
        "$st" --config-file "$config" run "$spec" --url "$url" \
        "${auth_args[@]}" --include-by "$selection" \
        --checks all --max-examples "$max_examples" --continue-on-failure --phases "$phases" \
        --request-timeout 10 --no-color \
        --report junit,har --report-dir "$report_dir/$scope" "${seed_args[@]}" \
        ${ST_EXTRA_ARGS:-}) 2>&1 | tee "$out" || rc=$?
    local n
    n="$(grep -oE '[0-9]+ generated' "$out" | tail -n1 | cut -d' ' -f1 || true)"
    total=$((total + ${n:-0}))
    summary+="  $scope: ${n:-?} test cases, exit status $rc"$'\n'
    [[ $rc -eq 0 ]] || failed=1
}

start=$(date +%s)
run_scope client "$client_token" '/security/0/clientToken == []'
run_scope worker "$worker_token" '/security/0/workerToken == []'
# The public operations link to nothing (the links lead to token-scoped ones): no stateful phase.
run_scope public "" '/security == []' examples,coverage,fuzzing
if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "schemathesis.sh: the server died during the run:" >&2
    tail -n 50 "$work/server.log" >&2
    failed=1
fi
echo
echo "schemathesis $have against $server, max-examples $max_examples, $(( $(date +%s) - start )) s:"
printf '%s' "$summary"
echo "  total: $total test cases; reports in $report_dir"
if [[ $failed -ne 0 ]]; then
    echo "FAILED: schemathesis found failures or errors (see above)"
    exit 1
fi
echo "OK"
