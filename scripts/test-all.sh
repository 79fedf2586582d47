#!/usr/bin/env bash
# Every test of mocapd, from a fresh clone: installs what it needs (the Python venv for the
# training tests and the independent MCAP reader), then runs the Rust and Python suites.
# Under CI=true, tests that need ../shared/data fail when it is missing instead of skipping.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

bash training/setup.sh
export MOCAP_PYTHON="$PWD/.venv/bin/python"

cargo test --workspace --locked
"$MOCAP_PYTHON" -m pytest -q training/tests
