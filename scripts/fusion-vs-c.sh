#!/usr/bin/env bash
# x-io Fusion's C AHRS update (FusionAhrsUpdate) beside mocap-fusion's updates, on the
# committed BROAD fixture slice, alternating in one run so both see the same machine load.
# Each line is the fastest and the median lap of 1000 updates (per IMU for the batch).
#
# Fusion (MIT, x-io Technologies) is not part of this repository: the script fetches its C
# source from PyPI (the `imufusion` sdist, pinned, with the pip of the test venv that
# `training/setup.sh` makes) into the target directory, compiles it with
# scripts/fusion-c/fusion_c_loop.c (gcc -O3 -march=native), and builds the `update_loop`
# example. Not run by the tests (it needs gcc and the package index).
#
#   scripts/fusion-vs-c.sh [ROUNDS [UPDATES]]     (default 3 rounds of 3 000 000 updates)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
updates=${2:-3000000}
target=${CARGO_TARGET_DIR:-target}
work="$target/fusion-c"
python=${MOCAP_PYTHON:-.venv/bin/python}
slice=tests/fixtures/broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv
version=1.3.3

if [ ! -f "$work/imufusion-$version/Fusion/FusionAhrs.c" ]; then
    mkdir -p "$work"
    "$python" -m pip download --quiet --no-binary :all: --no-deps --no-build-isolation \
        "imufusion==$version" -d "$work"
    tar -xzf "$work/imufusion-$version.tar.gz" -C "$work" "imufusion-$version/Fusion"
fi
fusion="$work/imufusion-$version/Fusion"
gcc -O3 -march=native -I"$fusion" scripts/fusion-c/fusion_c_loop.c "$fusion"/*.c -lm \
    -o "$work/fusion_c_loop"
cargo build --quiet --release --locked -p mocap-fusion --example update_loop
rust="$target/release/examples/update_loop"

echo "per update on $slice ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs))"
for round in $(seq "$rounds"); do
    echo "round $round"
    printf '  %-36s %s\n' "x-io Fusion C, FusionAhrsUpdate" "$("$work/fusion_c_loop" "$slice" "$updates")"
    for mode in madgwick-f32 madgwick-f64 robust-f32 batch-13 batch-26; do
        printf '  %-36s %s\n' "mocap-fusion $mode" "$("$rust" "$mode" "$updates")"
    done
done
