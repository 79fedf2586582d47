#!/usr/bin/env bash
# Everything behind docs/report.md, from nothing: the benchmarks, the training sets, the
# models (into models/, with their cards) and the report.
#
#   ./scripts/reproduce-report.sh [WORK_DIR]      # WORK_DIR default: bench-data/ (~9 GB)
#
# About 1.5 h on 2 cores (simulation ~3 min per benchmark, ~5 min per pair of models, the
# report a few minutes). Finished trials and models are kept, so an interrupted run picks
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

# One benchmark per garment, all from benchmark seed 1: the same subjects, motions and
# trial seeds in each, so the rows of the preset table differ only in the garment.
# `simulate --benchmark` keeps the trials already complete (a finished benchmark takes a
# second); the export is redone (~20 s), so an interrupted one never survives.
benchmark() { # NAME ARGS...
    local name=$1
    shift
    "$MOCAPD" simulate --benchmark "$WORK/$name" --seed 1 "$@"
    rm -rf "$WORK/ds_$name"
    "$MOCAPD" dataset "$WORK/$name" --out "$WORK/ds_$name" --split-seed 0
}
benchmark loose1 --looseness loose
benchmark tight1 --looseness tight
benchmark extreme1 --looseness extreme
benchmark loose2imu1 --looseness loose --imus-per-segment 2

# One model per estimator and garment: the paper's 4 × 128 network and 7-frame window, with
# mild input noise and weight decay (test RMSE 2.76° → 2.51° for the loose end-to-end
# model). The report picks models by their metadata and name (see `mocapd report --help`). Paper-feature variants (no orientation feature) go to
# models/paper/, which the report does not read, for the comparison in the model cards.
train() { # KIND DATASET NAME ARGS...
    local kind=$1 data=$2 name=$3
    shift 3
    [ -f "models/$name.onnx" ] && return
    mkdir -p "$(dirname "models/$name")"
    echo "training models/$name.onnx (progress: $WORK/train_${name//\//_}.log)"
    OMP_NUM_THREADS=1 "$PY" -m training.train --data "$WORK/$data" --output "$kind" \
        --out "models/$name.onnx" --epochs 40 --patience 6 --input-noise 0.3 --weight-decay 1e-3 \
        "$@" > "$WORK/train_${name//\//_}.log" 2>&1
    grep -E "^(test|unseen):" "$WORK/train_${name//\//_}.log" | sed "s|^|$name |"
}
# The hybrid and the end-to-end model of each garment train side by side, one core each
# (logs in WORK_DIR/train_*.log).
pair() { # DATASET SUFFIX ARGS...
    local data=$1 suffix=$2
    shift 2
    train e2e "$data" "e2e_default_13$suffix" "$@" &
    local e2e=$!
    train hybrid "$data" "hybrid_default_13$suffix" "$@"
    wait "$e2e"
}
pair ds_loose1 ""
pair ds_loose2imu1 _2imu
pair ds_loose1 _noir --ir off
pair ds_tight1 _tight
pair ds_extreme1 _extreme
train e2e ds_loose1 paper/e2e_default_13_paper --orientation none &
paper_e2e=$!
train hybrid ds_loose1 paper/hybrid_default_13_paper --orientation none
wait "$paper_e2e"
"$MOCAPD" report --benchmark "$WORK/loose1" --out docs --models models --split-seed 0 \
    --extra-benchmark "$WORK/tight1" --extra-benchmark "$WORK/extreme1" \
    --extra-benchmark "$WORK/loose2imu1"
echo "docs/report.md regenerated"
