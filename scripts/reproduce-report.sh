#!/usr/bin/env bash
# Everything behind docs/report.md, from nothing: the benchmarks, the training sets, the
# models (into models/, with their cards) and the report.
#
#   ./scripts/reproduce-report.sh [WORK_DIR]      # WORK_DIR default: bench-data/ (~9 GB)
#
# About 2 h on 2 cores (simulation ~6 min per benchmark of 690 trials, ~5 min to export
# the training set, ~30 min per model, the report a quarter of an hour). Finished trials and models are kept, so an interrupted run picks
# up where it stopped; delete a model to retrain it. Seeds are fixed: the same commands
# give the same benchmarks, datasets and split; training is seeded (seed 0) and
# deterministic on one machine.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-bench-data}
mkdir -p "$WORK"
export RUST_LOG=${RUST_LOG:-error}

cargo build --release --locked --bin mocapd
MOCAPD=target/release/mocapd
bash training/setup.sh
PY=.venv/bin/python

# One benchmark per garment, all from benchmark seed 2026: the planner's hold-outs are the
# same in each (training subjects 1-96, validation 97-108, test 109-120; CMU performers by
# folder; the workwear garment family held out), so the rows differ only in the garment.
# `simulate --benchmark` keeps the trials already complete (a finished benchmark takes a
# second); exports are redone, so an interrupted one never survives.
for preset in loose tight extreme; do
    "$MOCAPD" simulate --benchmark "$WORK/$preset" --seed 2026 --looseness "$preset"
done
"$MOCAPD" simulate --benchmark "$WORK/loose2imu" --seed 2026 --looseness loose --imus-per-segment 2
# One training set over the three garments (trial ids prefixed by preset): the end-to-end
# model serves every garment, and its gate learns where the rotation chain is already right.
rm -rf "$WORK/ds_mixed"
"$MOCAPD" dataset "$WORK/loose" "$WORK/tight" "$WORK/extreme" --out "$WORK/ds_mixed"

# The shipped end-to-end model: a gated residual on the baseline (q = q_baseline ·
# exp(σ(c)·r), a closed gate is the rotation chain), the paper's 4 × 128 network and 7-frame
# window; input noise and weight decay chosen on the validation trials (validation MAE
# 9.90° against 9.94° without them; the baseline's is 12.09°). Training only opens the
# train and validation splits.
train() { # KIND DATASET NAME ARGS...
    local kind=$1 data=$2 name=$3
    shift 3
    [ -f "models/$name.onnx" ] && return
    mkdir -p "$(dirname "models/$name")"
    echo "training models/$name.onnx (progress: $WORK/train_${name//\//_}.log)"
    OMP_NUM_THREADS=1 "$PY" -m training.train --data "$WORK/$data" --output "$kind" \
        --out "models/$name.onnx" "$@" > "$WORK/train_${name//\//_}.log" 2>&1
    grep -E "^validation" "$WORK/train_${name//\//_}.log" | sed "s|^|$name |"
}
train e2e ds_mixed e2e_default_13 --form gated --epochs 12 --patience 3 --input-noise 0.3 --weight-decay 1e-3
# Gate floors, per joint, chosen on the validation trials only (mocap_lab::gate_floor: a
# joint keeps the network only where it is at or below the rotation chain on every garment
# the file serves and every motion source). The same network ships once for any garment
# and once per garment, with that garment's floors. Rerunning gives the same floors: the
# sweep replaces the old ones.
floors() { # MODEL PRESET...
    local model=$1
    shift
    local benchmarks=()
    for preset in "$@"; do benchmarks+=(--benchmark "$WORK/$preset"); done
    "$MOCAPD" gate-floor --model "models/$model.onnx" --out "models/$model.onnx" "${benchmarks[@]}" \
        > "$WORK/floors_$model.md"
    tail -1 "$WORK/floors_$model.md"
}
for preset in loose tight extreme; do
    [ -f "models/e2e_default_13_$preset.onnx" ] || cp models/e2e_default_13.onnx "models/e2e_default_13_$preset.onnx"
    floors "e2e_default_13_$preset" "$preset"
done
floors e2e_default_13 loose tight extreme
# The hybrid: its output is already a correction (a zero displacement is the baseline).
train hybrid ds_mixed hybrid_default_13 --epochs 12 --patience 3 --input-noise 0.3 --weight-decay 1e-3
# The models without a gate (generation 1): per joint, the network or the baseline.
[ -f models/hybrid_default_13_loose.onnx ] || cp models/hybrid_default_13.onnx models/hybrid_default_13_loose.onnx
floors hybrid_default_13 loose tight extreme
floors hybrid_default_13_loose loose
floors hybrid_default_13_tight tight
floors hybrid_default_13_extreme extreme
floors e2e_default_13_noir loose tight extreme
floors hybrid_default_13_noir loose tight extreme
"$MOCAPD" report --benchmark "$WORK/loose" --out docs --models models \
    --extra-benchmark "$WORK/tight" --extra-benchmark "$WORK/extreme" \
    --extra-benchmark "$WORK/loose2imu"
echo "docs/report.md regenerated"
