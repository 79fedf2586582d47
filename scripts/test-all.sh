#!/usr/bin/env bash
# Every test of mocapd, from a fresh clone: installs what it needs (the Python venv for the
# training tests and the independent MCAP reader), then runs the Rust and Python suites and,
# as root, installs the Debian package for real (scripts/package-test.sh).
# Under CI=true, tests that need ../shared/data fail when it is missing instead of skipping.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

bash training/setup.sh
export MOCAP_PYTHON="$PWD/.venv/bin/python"

cargo test --workspace --locked
"$MOCAP_PYTHON" -m pytest -q training/tests

# The Debian package, installed for real from the test build (needs root for dpkg).
if [[ $(id -u) -eq 0 ]] && command -v dpkg >/dev/null; then
    ./scripts/package-test.sh
else
    echo "test-all: NOTICE: not root (or no dpkg): scripts/package-test.sh, the Debian package test, did not run"
fi
