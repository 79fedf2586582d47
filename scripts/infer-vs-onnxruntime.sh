#!/usr/bin/env bash
# The project's tract runner beside onnxruntime (its Python package, from the test venv) on
# the same model files, one frame per call, alternating in one run so both see the same
# machine load: each round times tract, onnxruntime with its default threading, and
# onnxruntime on one thread. Prints mean, median and p99 per call, then per model the
# per-round ratio of tract to the faster onnxruntime (training/timing_summary.py); no assertion.
#
#   scripts/infer-vs-onnxruntime.sh [ROUNDS] [MODEL.onnx ...]
#       (default 3 rounds of models/e2e_default_13.onnx and models/hybrid_default_13_loose.onnx)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
shift || true
models=("$@")
[ ${#models[@]} -gt 0 ] || models=(models/e2e_default_13.onnx models/hybrid_default_13_loose.onnx)
target=${CARGO_TARGET_DIR:-target}
python=${MOCAP_PYTHON:-.venv/bin/python}
cargo build --quiet --release --locked -p mocap-infer --example infer_timing
log=$(mktemp)
trap 'rm -f "$log"' EXIT
for round in $(seq "$rounds"); do
    echo "round $round"
    "$target/release/examples/infer_timing" "${models[@]}" | sed 's/^/  /'
    "$python" -m training.bench_onnxruntime "${models[@]}" | sed 's/^/  /'
    "$python" -m training.bench_onnxruntime --threads 1 "${models[@]}" | sed 's/^/  /'
done | tee "$log"
"$python" -m training.timing_summary < "$log"
