#!/usr/bin/env bash
# Creates <repo>/.venv with the pinned training requirements. Idempotent: when the venv
# exists and was installed from the current requirements.txt, it does nothing.
#   bash training/setup.sh            # then: .venv/bin/python -m pytest training/tests
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
requirements="$repo/training/requirements.txt"
stamp="$venv/.training-requirements.sha256"
python="${PYTHON:-python3}"

wanted="$(sha256sum "$requirements" | cut -d' ' -f1)"
if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$wanted" ]]; then
    echo "training/setup.sh: $venv is up to date"
    exit 0
fi
if [[ ! -x "$venv/bin/python" ]]; then
    echo "training/setup.sh: creating $venv"
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$requirements"
echo "$wanted" > "$stamp"
echo "training/setup.sh: installed $(wc -l < "$requirements") requirement lines into $venv"
