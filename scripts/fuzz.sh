#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/ for a bounded time and fails if any of them finds a
# crash (a panic, a failed assertion, a sanitizer report, a timeout or running out of
# memory). From a clean clone: installs cargo-fuzz if it is missing (about 1 minute of
# building here), copies the seed corpora from the repository's fixtures (fuzz/seeds.txt),
# builds all targets once, then fuzzes each for FUZZ_SECONDS.
#
#   scripts/fuzz.sh                    # every target, 60 s each, one per core at a time
#   FUZZ_SECONDS=10 scripts/fuzz.sh bvh datagram
#   FUZZ_JOBS=1 scripts/fuzz.sh         # one target at a time
#
# Needs the nightly toolchain (libFuzzer's instrumentation is nightly-only); `+nightly`
# overrides the stable toolchain that rust-toolchain.toml pins for the rest of the project.
# A crash's input is left in fuzz/artifacts/<target>/; replay it with
#   cargo +nightly fuzz run <target> fuzz/artifacts/<target>/<file>
# and commit it as a regression test in the crate it belongs to.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

seconds="${FUZZ_SECONDS:-60}"
# libFuzzer reads -max_total_time=0 as "no limit": a bounded run needs at least a second.
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || (( seconds < 1 )); then
    echo "fuzz.sh: FUZZ_SECONDS=$seconds: expected whole seconds >= 1" >&2
    exit 1
fi
toolchain="${FUZZ_TOOLCHAIN:-nightly}"
sanitizer="${FUZZ_SANITIZER:-address}"
# The fuzz build has its own flags and its own target dir, apart from the project's.
unset CARGO_TARGET_DIR
target_dir="$PWD/fuzz/target"

if ! rustup run "$toolchain" rustc --version >/dev/null 2>&1; then
    echo "fuzz.sh: the $toolchain toolchain is not installed (rustup toolchain install $toolchain)" >&2
    exit 1
fi
if ! cargo "+$toolchain" fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: installing cargo-fuzz"
    started=$SECONDS
    # Unoptimised (--debug): it only drives cargo, and builds in a fraction of the time.
    cargo install cargo-fuzz --locked --debug
    echo "fuzz.sh: cargo-fuzz installed in $((SECONDS - started)) s"
fi

python3 fuzz/seed_corpora.py

if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo "+$toolchain" fuzz list)
fi
started=$SECONDS
cargo "+$toolchain" fuzz build --sanitizer "$sanitizer" --target-dir "$target_dir"
echo "fuzz.sh: built ${#targets[@]} targets in $((SECONDS - started)) s"

# One target per core at a time; each writes its own log, printed when it ends.
jobs="${FUZZ_JOBS:-$(nproc)}"
logs="$target_dir/logs"
mkdir -p "$logs"
run_target() {
    local target="$1"
    # -timeout: one input running 10 s is a hang; -rss_limit_mb: memory really used (the
    # machine's is shared); -malloc_limit_mb: one allocation above 4200 MiB. The mcap crate
    # reserves (without touching) a string's declared u32 length before reading it, up to
    # 4 GiB of address space for a corrupt file: that is not a crash, memory used is. libFuzzer
    # exits non-zero on a crash and writes the input to artifacts/.
    cargo "+$toolchain" fuzz run "$target" --sanitizer "$sanitizer" \
        --target-dir "$target_dir" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=4200 \
        -print_final_stats=1 \
        >"$logs/$target.log" 2>&1
}
declare -A running=()
failed=()
reap() {
    local pid target
    for pid in "${!running[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then
            target="${running[$pid]}"
            if wait "$pid"; then
                echo "fuzz.sh: $target: no crash ($(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$logs/$target.log" | grep -o '[0-9]*$' || echo '?') runs)"
            else
                failed+=("$target")
                echo "fuzz.sh: $target FAILED; its log:" >&2
                tail -n 40 "$logs/$target.log" >&2
            fi
            unset "running[$pid]"
        fi
    done
}
for target in "${targets[@]}"; do
    while [ "${#running[@]}" -ge "$jobs" ]; do
        sleep 1
        reap
    done
    echo "fuzz.sh: $target for ${seconds} s"
    run_target "$target" &
    running[$!]="$target"
done
while [ "${#running[@]}" -gt 0 ]; do
    sleep 1
    reap
done

if [ "${#failed[@]}" -gt 0 ]; then
    echo "fuzz.sh: crashes in: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
    exit 1
fi
echo "fuzz.sh: ${#targets[@]} targets ran ${seconds} s each without a crash"
