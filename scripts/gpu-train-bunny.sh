#!/usr/bin/env bash
# The paper preset on the bunny dataset on a real GPU (meant to finish in under 10 minutes
# there): MVS at 1600 px, then 30,000 training iterations, printing iterations per second
# and the held-out scores. Usage: scripts/gpu-train-bunny.sh [DATASET_DIR] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
dataset="${1:-../shared/datasets/bunny}"
out="${2:-target/gpu-train-bunny}"
cargo build --release --quiet --bin comvs
target="${CARGO_TARGET_DIR:-target}"
rm -rf "$out"
start=$(date +%s.%N)
"$target/release/comvs" train "$dataset" --out "$out" --preset paper
end=$(date +%s.%N)
python3 - "$out/metrics.json" "$start" "$end" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
t = m["train"] if "train" in m else m
wall = float(sys.argv[3]) - float(sys.argv[2])
print(f"adapter            {t['adapter']}")
print(f"iterations/s       {1.0 / t['seconds_per_iteration']:.1f}")
print(f"training seconds   {t['seconds']:.1f} (whole command {wall:.1f} s)")
print(f"splats             {t['splats']}")
print(f"held-out PSNR      {t['held_out_psnr']:.2f} dB, SSIM {t['held_out_ssim']:.3f}")
PY
