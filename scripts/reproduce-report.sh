#!/usr/bin/env bash
# Everything behind docs/report.md, from nothing: the benchmarks, the training sets, the
# models (into models/, with their cards) and the report.
#
#   ./scripts/reproduce-report.sh [WORK_DIR]      # WORK_DIR default: bench-data/ (~13 GB)
#
# About 4 h on 2 cores (simulation ~2 min per benchmark of 870 trials, ~2 min to export
# the training set, 10-30 min per form of thirteen — nine compared, two for IR off, two for
# 2 IMUs per segment — two at a time if you run them by hand, gate floors ~40 min, the
# report ~4 min). Finished trials and models are kept, so an
# interrupted run picks up where it stopped; delete a model to retrain it. Seeds are fixed: the same commands
# give the same benchmarks, datasets and split; training is seeded (seed 0) and
# deterministic on one machine.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-bench-data}
mkdir -p "$WORK"
export RUST_LOG=${RUST_LOG:-error}

cargo build --release --locked --bin mocapd
MOCAPD=${CARGO_TARGET_DIR:-target}/release/mocapd
bash training/setup.sh
PY=.venv/bin/python

# One benchmark per garment, all from benchmark seed 2026: the planner's hold-outs are the
# same in each (training subjects 1-96, validation 97-108, test 109-120; CMU performers by
# folder, and one whole take of each training performer validates: 001_14, 005_12, 006_12;
# the workwear garment family held out), so the rows differ only in the garment. A trial an
# earlier plan had and this one has not is removed from the folder.
# `simulate --benchmark` keeps the trials already complete (a finished benchmark takes a
# second); exports are redone, so an interrupted one never survives.
# Each training performer's CMU clip is played by 8 subjects (each trial its own body, garment
# draw, mirroring and warp; validation and test clips by 2, as before): 8 rather than 2 was
# chosen on validation (the local hybrid's floored RMSE / baseline, loose 0.870 -> 0.787,
# its held-out-performer clips 13.16 -> 11.36 degrees); every other trial is unchanged.
CLIPS=(--train-clip-subjects 8)
for preset in loose tight extreme; do
    "$MOCAPD" simulate --benchmark "$WORK/$preset" --seed 2026 --looseness "$preset" "${CLIPS[@]}"
done
"$MOCAPD" simulate --benchmark "$WORK/loose2imu" --seed 2026 --looseness loose --imus-per-segment 2 \
    "${CLIPS[@]}"
# One training set over the three garments (trial ids prefixed by preset): the end-to-end
# model serves every garment, and its gate learns where the rotation chain is already right.
rm -rf "$WORK/ds_mixed"
"$MOCAPD" dataset "$WORK/loose" "$WORK/tight" "$WORK/extreme" --out "$WORK/ds_mixed"

# The forms, trained side by side on the same training set with the same budget and
# validation rule (input noise and weight decay as chosen on validation for generation 2;
# early stopping on validation MAE): the section "Forms compared" of the report scores them
# all. Training only opens the train and validation splits.
COMPARE="$WORK/compare"
DATA="$WORK/ds_mixed"
mkdir -p "$COMPARE"
variant() { # KIND NAME ARGS...: trained on $DATA into $COMPARE
    local kind=$1 name=$2
    shift 2
    [ -f "$COMPARE/$name.onnx" ] && return
    echo "training $COMPARE/$name.onnx (progress: $WORK/train_$name.log)"
    OMP_NUM_THREADS=1 "$PY" -m training.train --data "$DATA" --output "$kind" \
        --out "$COMPARE/$name.onnx" --epochs 12 --patience 3 --input-noise 0.3 --weight-decay 1e-3 \
        "$@" > "$WORK/train_$name.log" 2>&1
    grep -E "^validation" "$WORK/train_$name.log" | sed "s|^|$name |"
}
variant e2e e2e_absolute --form absolute
variant e2e e2e_residual --form residual
variant e2e e2e_gated --form gated
variant e2e e2e_gated_gru --form gated --architecture gru --window 1 --layers 2
variant e2e e2e_local_gated --form gated --architecture local --baseline-input
# (A 28-epoch, patience-4 budget of the local network was dropped: on this training set it
# stopped at the 12-epoch run's best epoch, so the two were one network, scored twice.)
variant hybrid hybrid_mlp
variant hybrid hybrid_local --architecture local --baseline-input
# The two local networks again, trained so that every (garment, motion source) group counts
# the same in the loss and stopped on a per-group validation ratio like the shipping rule's
# (each group's MAE over the rotation chain's, averaged; for the hybrid, its displacement
# error over that of no displacement): the procedural patterns and daily
# activities hold 72 % of the training frames and 90 % of the validation frames, so the
# plain loss and the plain validation MAE favour the motion the held-out categories are not.
variant e2e e2e_local_gated_balanced --form gated --architecture local --baseline-input \
    --balance sources --validation-score source_ratio
variant hybrid hybrid_local_balanced --architecture local --baseline-input \
    --balance sources --validation-score source_ratio
# (Measured and not a variant: the balanced local end-to-end network trained on the mean
# squared wrapped Euler error, --loss euler_mse, since the report scores the RMSE: validation
# RMSE 11.28 against 10.34 deg and MAE 4.67 against 3.55 deg with the same 12-epoch budget
# (best epoch 11 of 12), and by the shipping rule below 0.747 against 0.601 with floors
# (0.621 against 0.529 as trained); stop 30, on the validation set before its CMU takes.)
# Gate floors, per joint, chosen on the validation trials only (mocap_lab::gate_floor: a
# joint keeps the network only where it is at or below the rotation chain on every garment
# the file serves and every motion source, and the gain holds when each set's trials are
# resampled, at the confidence a split-half check of the validation subjects chooses for
# that model; a model without a gate: per joint the network or the baseline). Rerunning
# gives the same floors: the sweep replaces the old ones (the bootstrap is seeded).
mkdir -p "$WORK/floors"
floors() { # MODEL OUT PRESET...: the sweep into $WORK/floors/<OUT's name>.{md,json}
    local model=$1 out=$2 report
    shift 2
    report="$WORK/floors/$(basename "${out%.onnx}")"
    local benchmarks=()
    for preset in "$@"; do benchmarks+=(--benchmark "$WORK/$preset"); done
    "$MOCAPD" gate-floor --model "$model" --out "$out" --json "$report.json" "${benchmarks[@]}" \
        > "$report.md"
    tail -1 "$report.md"
}
for name in e2e_absolute e2e_residual e2e_gated e2e_gated_gru e2e_local_gated e2e_local_gated_balanced \
    hybrid_mlp hybrid_local hybrid_local_balanced; do
    # Floors chosen since the model was trained (its card) are kept, as trained models are.
    if [ "$WORK/floors/$name.json" -nt "$COMPARE/$name.md" ]; then continue; fi
    floors "$COMPARE/$name.onnx" "$COMPARE/$name.onnx" loose tight extreme
done
# The shipped form of each estimator: the one whose RMSE, relative to the baseline's, is
# lowest on the validation trials (mean over the garments and motion sources, with the
# floors for all three garments; a tie, as trained). No test trial is read for it.
best() { # KIND: the variant of that estimator with the lowest mean validation ratio
    "$PY" - "$WORK/floors" "$1" <<'PYTHON'
import json, pathlib, sys
folder, kind = pathlib.Path(sys.argv[1]), sys.argv[2]
def ratio(scores, sets):
    values = [s["rmse_deg"] / v["baseline"]["rmse_deg"] for s, v in zip(scores, sets)]
    return sum(values) / len(values)
def key(path):
    # With its floors; ties (every joint the baseline's) broken by the network as trained.
    choice = json.loads(path.read_text())
    trained = next(r["scores"] for r in choice["rows"] if r["floor"] == 0)
    return ratio(choice["chosen"], choice["sets"]), ratio(trained, choice["sets"])
names = ("absolute", "residual", "gated", "gated_gru", "local_gated", "local_gated_balanced", "mlp", "local",
         "local_balanced")
paths = [folder / f"{kind}_{n}.json" for n in names]
scores = {p.stem: key(p) for p in paths if p.exists()}
for name, (floored, trained) in sorted(scores.items(), key=lambda item: item[1]):
    print(f"{name}: validation RMSE / baseline {floored:.3f} with floors, {trained:.3f} as trained", file=sys.stderr)
print(min(scores, key=scores.get))
PYTHON
}
ship() { # KIND VARIANT: models/KIND_default_13.onnx (any garment) and one per garment
    local kind=$1 variant=$2 name
    echo "shipping $variant as models/${kind}_default_13*.onnx (chosen on validation)"
    for preset in "" _loose _tight _extreme; do
        name="${kind}_default_13$preset"
        if [ -z "$preset" ]; then
            cp "$COMPARE/$variant.onnx" "models/$name.onnx"
            cp "$WORK/floors/$variant.md" "$WORK/floors/$name.md"
        else
            floors "$COMPARE/$variant.onnx" "models/$name.onnx" "${preset#_}"
        fi
        { cat "$COMPARE/$variant.md"; echo; echo "## Gate floors (chosen after training, on validation trials only)"
          echo; cat "$WORK/floors/$name.md"; } > "models/$name.md"
    done
}
[ -f models/e2e_default_13.onnx ] || ship e2e "$(best e2e)"
[ -f models/hybrid_default_13.onnx ] || ship hybrid "$(best hybrid)"
# A form trained for another input, floored on the benchmarks it serves and shipped under
# NAME with its card (where the file in models/ is not that model already).
ship_one() { # VARIANT NAME PRESET...: $COMPARE/VARIANT.onnx -> models/NAME.onnx
    local variant=$1 name=$2
    shift 2
    if [ ! "$WORK/floors/$variant.json" -nt "$COMPARE/$variant.md" ]; then
        floors "$COMPARE/$variant.onnx" "$COMPARE/$variant.onnx" "$@"
    fi
    cmp -s "$COMPARE/$variant.onnx" "models/$name.onnx" && return
    echo "shipping $variant as models/$name.onnx"
    cp "$COMPARE/$variant.onnx" "models/$name.onnx"
    cp "$WORK/floors/$variant.md" "$WORK/floors/$name.md"
    { cat "$COMPARE/$variant.md"; echo; echo "## Gate floors (chosen after training, on validation trials only)"
      echo; cat "$WORK/floors/$name.md"; } > "models/$name.md"
}
# IR off (generation 5): the two shipped forms trained on the same export without the IR
# channels, floored for all three garments. They replaced the generation-1 files (five
# patterns of an earlier benchmark), whose floors left them every joint the baseline's:
# by the validation rule 1.000 -> 0.895 (end-to-end, six joints kept at confidence 0.9) and a
# tie at 1.000 for the hybrid (every joint the baseline's), broken as trained (0.889 against
# generation 1's 1.344).
COMPARE="$WORK/compare_noir"
mkdir -p "$COMPARE"
variant e2e e2e_local_gated_balanced_noir --ir off --form gated --architecture local --baseline-input \
    --balance sources --validation-score source_ratio
variant hybrid hybrid_local_noir --ir off --architecture local --baseline-input
ship_one e2e_local_gated_balanced_noir e2e_default_13_noir loose tight extreme
ship_one hybrid_local_noir hybrid_default_13_noir loose tight extreme
# The 2-IMU garment (generation 5): the two shipped local forms, source-balanced, trained on
# the 2-IMU benchmark's own export and floored on its validation trials. They replaced the
# generation-1 files (trained on 96 trials of five patterns), whose floors on this
# validation set left them every joint the baseline's: by the validation rule 1.000 -> 0.667
# (end-to-end) and 1.000 -> 0.818 (hybrid).
rm -rf "$WORK/ds_loose2imu"
"$MOCAPD" dataset "$WORK/loose2imu" --out "$WORK/ds_loose2imu"
DATA="$WORK/ds_loose2imu"
COMPARE="$WORK/compare2imu"
mkdir -p "$COMPARE"
variant e2e e2e_local_gated_balanced_2imu --form gated --architecture local --baseline-input \
    --balance sources --validation-score source_ratio
variant hybrid hybrid_local_balanced_2imu --architecture local --baseline-input \
    --balance sources --validation-score source_ratio
ship_one e2e_local_gated_balanced_2imu e2e_default_13_2imu loose2imu
ship_one hybrid_local_balanced_2imu hybrid_default_13_2imu loose2imu
COMPARE="$WORK/compare"
"$MOCAPD" report --benchmark "$WORK/loose" --out docs --models models --compare "$COMPARE" \
    --extra-benchmark "$WORK/tight" --extra-benchmark "$WORK/extreme" \
    --extra-benchmark "$WORK/loose2imu"
echo "docs/report.md regenerated"
