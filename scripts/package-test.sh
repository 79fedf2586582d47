#!/usr/bin/env bash
# The Debian package, installed for real: builds it with cargo-deb from an already built
# `mocapd` (default: the test build, target/debug/mocapd), installs it with dpkg, runs
#   mocapd run --config /etc/mocapd/mocapd.toml --estimator e2e
# as the package's `mocapd` user from `/` (so the model can only come from
# /usr/share/mocapd/models), streams a simulated garment into it over loopback UDP, checks
# that calibrated end-to-end frames come out, and purges the package again.
#
#   scripts/package-test.sh [--profile dev|release]
#
# Needs root (dpkg). Installs cargo-deb if it is missing (about 2 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
profile=dev
[[ "${1:-}" == "--profile" ]] && profile="$2"
target_dir="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')"
bin_dir="$target_dir/$([[ $profile == dev ]] && echo debug || echo "$profile")"
[[ -x "$bin_dir/mocapd" ]] || { echo "package-test: $bin_dir/mocapd is not built" >&2; exit 1; }
[[ $(id -u) -eq 0 ]] || { echo "package-test: needs root (dpkg -i)" >&2; exit 1; }

if ! cargo deb --version >/dev/null 2>&1; then
    echo "package-test: installing cargo-deb"
    cargo install cargo-deb --locked --version 3.6.2 --no-default-features --quiet
fi

deb="$(cargo deb -p mocapd --no-build --profile "$profile" --output "$target_dir/debian/" 2>&1 | tail -1)"
[[ -f "$deb" ]] || { echo "package-test: cargo deb did not make a package: $deb" >&2; exit 1; }
echo "package-test: built $deb ($(du -h "$deb" | cut -f1))"

cleanup() {
    [[ -n "${service:-}" ]] && kill "$service" 2>/dev/null || true
    dpkg --purge mocapd >/dev/null 2>&1 || true
    rm -rf "${work:-}"
}
trap cleanup EXIT
dpkg --purge mocapd >/dev/null 2>&1 || true
dpkg -i "$deb" >/dev/null
for path in /usr/bin/mocapd /etc/mocapd/mocapd.toml /usr/share/mocapd/models/e2e_default_13.onnx \
    /lib/systemd/system/mocapd.service; do
    [[ -e "$path" ]] || { echo "package-test: $path not installed" >&2; exit 1; }
done
getent passwd mocapd >/dev/null || { echo "package-test: no mocapd user" >&2; exit 1; }
if command -v systemd-analyze >/dev/null; then
    # The installed unit parses, and every path it names exists.
    systemd-analyze verify /lib/systemd/system/mocapd.service
fi

work="$(mktemp -d)"
chmod 755 "$work"
port="$(python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
# setpriv execs the service itself as the package's user (runuser would sit between, and
# turn the SIGTERM below into a failure of its own).
(cd / && exec setpriv --reuid mocapd --regid mocapd --init-groups -- /usr/bin/mocapd run --config /etc/mocapd/mocapd.toml \
    --estimator e2e --bind "127.0.0.1:$port" --no-http >"$work/frames.jsonl" 2>"$work/service.log") &
service=$!
sleep 1
"$bin_dir/mocapd" simulate --udp "127.0.0.1:$port" --motion boxing --seconds 5 --seed 3 >/dev/null
sleep 0.5
kill -TERM "$service"
wait "$service" || { echo "package-test: the service failed:" >&2; cat "$work/service.log" >&2; exit 1; }
service=

python3 - "$work/frames.jsonl" <<'PY'
import json, sys
frames = [json.loads(line) for line in open(sys.argv[1])]
calibrated = [f for f in frames if f["calibrated"]]
assert len(frames) > 150, f"only {len(frames)} frames"
assert calibrated, "never calibrated"
assert all(f["estimator"] == "e2e" for f in frames), {f["estimator"] for f in frames}
valid = sum(j["valid"] and not j.get("fallback", False) for f in calibrated for j in f["joints"])
assert valid > 0.9 * 12 * len(calibrated), f"{valid} network joints of {12 * len(calibrated)}"
print(f"package-test: {len(frames)} frames, {len(calibrated)} calibrated, end-to-end estimator from /usr/share/mocapd/models")
PY
dpkg --purge mocapd >/dev/null
[[ ! -e /usr/bin/mocapd ]] || { echo "package-test: /usr/bin/mocapd left after purge" >&2; exit 1; }
echo "package-test: installed, ran and purged $(basename "$deb")"
