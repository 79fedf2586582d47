#!/usr/bin/env bash
# Every test of mocapd, from a fresh clone: installs what it needs (the Python venv for the
# training tests and the independent MCAP reader), then runs the Rust and Python suites, as
# root installs the Debian package for real (scripts/package-test.sh), and runs every fuzz
# target for a bounded time (scripts/fuzz.sh).
# Under CI=true, tests that need ../shared/data fail when it is missing instead of skipping.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

# How long each stage takes, printed as it ends (CI's budget is 40 minutes on 2 cores).
stage_started=$SECONDS
stage_done() { # NAME
    local took=$((SECONDS - stage_started))
    echo "test-all: $1 took $((took / 60))m $((took % 60))s (at $((SECONDS / 60))m $((SECONDS % 60))s)"
    stage_started=$SECONDS
}

# The venv installs (mostly download and unpacking) while the Rust tests build: no test
# runs before it is ready.
venv_log="$(mktemp)"
bash training/setup.sh > "$venv_log" 2>&1 &
venv_pid=$!
trap 'kill "$venv_pid" 2>/dev/null || true; rm -f "$venv_log"' EXIT
export MOCAP_PYTHON="$PWD/.venv/bin/python"

# What the run occupies on disk, printed at each stage so a full disk is diagnosable.
disk_report() {
    echo "test-all: disk $1: $(df -h --output=avail . | tail -1 | tr -d ' ') free;" \
        "$(du -sh target .venv fuzz/target 2>/dev/null | awk '{printf "%s %s  ", $2, $1}')"
}

# Debian packages that tests drive for real: headless Chromium for the live 3D view, a
# mosquitto broker and its clients for the MQTT output. As root they are installed when
# missing; otherwise the tests that need them skip with a notice (under CI=true they fail).
missing=()
command -v chromium >/dev/null || missing+=(chromium)
{ command -v mosquitto || [[ -x /usr/sbin/mosquitto ]]; } >/dev/null || missing+=(mosquitto)
command -v mosquitto_sub >/dev/null || missing+=(mosquitto-clients)
if ((${#missing[@]})); then
    if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
    else
        echo "test-all: NOTICE: ${missing[*]} missing and not root: the tests that need them skip"
    fi
fi

cargo test --workspace --locked --no-run
stage_done "the Rust test build"
if ! wait "$venv_pid"; then
    cat "$venv_log" >&2
    echo "test-all: training/setup.sh failed (its output above)" >&2
    exit 1
fi
cat "$venv_log"
rm -f "$venv_log"
disk_report "after the Python venv and the test build"
cargo test --workspace --locked
stage_done "the Rust tests"
disk_report "after the Rust tests"
"$MOCAP_PYTHON" -m pytest -q training/tests
stage_done "the Python tests"

# The Debian package, installed for real from the test build (needs root for dpkg).
if [[ $(id -u) -eq 0 ]] && command -v dpkg >/dev/null; then
    ./scripts/package-test.sh
    stage_done "the package test"
else
    echo "test-all: NOTICE: not root (or no dpkg): scripts/package-test.sh, the Debian package test, did not run"
fi

# CI machines have little disk: the fuzz build (its own flags, its own target dir) would
# otherwise sit beside the whole test build. Every step that needs the test build has run.
if [[ "${CI:-}" == "true" ]]; then
    disk_report "before the fuzz build"
    echo "test-all: CI: removing the test build before the fuzz build"
    cargo clean --quiet
fi

# Every cargo-fuzz target for a bounded time (FUZZ_SECONDS each, 60 by default, one target
# per core at a time; nightly toolchain, cargo-fuzz installed if missing).
# FUZZ_SECONDS=0 skips it outside CI.
if [[ "${FUZZ_SECONDS:-60}" == "0" && "${CI:-}" != "true" ]]; then
    echo "test-all: NOTICE: FUZZ_SECONDS=0: scripts/fuzz.sh did not run"
elif rustup run nightly rustc --version >/dev/null 2>&1; then
    ./scripts/fuzz.sh
    stage_done "the fuzz build and run"
elif [[ "${CI:-}" == "true" ]]; then
    echo "test-all: the nightly toolchain is missing (rustup toolchain install nightly); CI=true requires the fuzz run" >&2
    exit 1
else
    echo "test-all: NOTICE: no nightly toolchain: scripts/fuzz.sh did not run"
fi
disk_report "at the end"
