#!/usr/bin/env bash
# Fuzzes each named target (all of them by default) for FUZZ_SECONDS (600) one after
# another, then minimises its corpus into fuzz/corpus/TARGET. Logs go to $FUZZ_LOGS.
# One libFuzzer process at a time: the machine is shared.
set -u
cd "$(dirname "$0")"
export RUSTC_BOOTSTRAP=1 # cargo-fuzz needs -Zsanitizer=address; stable rustc with this allows it
SECONDS_PER_TARGET=${FUZZ_SECONDS:-600}
LOGS=${FUZZ_LOGS:-/var/tmp/comvs-fuzz-logs}
mkdir -p "$LOGS"
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(colmap_text colmap_binary transforms_json fused_ply_vis pfm relative_path content_range gaussian_ply)
for t in "${targets[@]}"; do
    features=()
    case $t in
        content_range) features=(--features server) ;;
        gaussian_ply) features=(--features worker) ;;
    esac
    mkdir -p "corpus-work/$t" "corpus/$t"
    echo "== $t: fuzzing ${SECONDS_PER_TARGET}s" >&2
    cargo fuzz run "${features[@]}" "$t" "corpus-work/$t" "corpus/$t" -- \
        -max_total_time="$SECONDS_PER_TARGET" -rss_limit_mb=2048 -malloc_limit_mb=2048 \
        -timeout=10 -print_final_stats=1 >"$LOGS/$t.log" 2>&1
    echo "== $t: exit $?" >&2
    grep -E '^#[0-9]+ +DONE|stat::number_of_executed_units|SUMMARY|ERROR' "$LOGS/$t.log" | tail -4 >&2
    # Minimise the checked-in corpus together with what this run found. A plain cmin keeps
    # every input with a new (edge, hit-count bucket) feature, often over a thousand files;
    # a set-cover merge on edges alone keeps all the edge coverage in far fewer (< 200).
    cp -n "corpus/$t"/* "corpus-work/$t"/ 2>/dev/null
    cargo fuzz cmin "${features[@]}" "$t" "corpus-work/$t" -- -set_cover_merge=1 \
        -use_counters=0 -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
        >"$LOGS/$t.cmin.log" 2>&1
    rm -rf "corpus/$t" && cp -r "corpus-work/$t" "corpus/$t"
    echo "== $t: corpus $(ls "corpus/$t" | wc -l) files, $(du -sh "corpus/$t" | cut -f1)" >&2
done
