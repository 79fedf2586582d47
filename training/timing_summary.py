"""Per-round ratios of ``scripts/infer-vs-onnxruntime.sh``'s output, one line per model.

    scripts/infer-vs-onnxruntime.sh 6 ... | .venv/bin/python -m training.timing_summary

Each round times tract, onnxruntime with its default threading and onnxruntime on one
thread, one after the other; a round's ratio is tract's median over the faster of the two
onnxruntime medians of that round, so both engines are compared at the same machine load.
Prints the ratios' median and range, and each engine's best median over the rounds (on a
shared machine load only ever slows a run, so the best is the least disturbed figure).
"""

from __future__ import annotations

import re
import statistics
import sys
from collections import defaultdict
from collections.abc import Iterable

# "  e2e_default_13.onnx: mean 54.9 µs, median 54.8 µs, p99 104.1 µs"
_TIMING = re.compile(r"^\s*(\S+): mean [\d.]+ µs, median ([\d.]+) µs")


def parse(lines: Iterable[str]) -> dict[str, list[dict[str, float]]]:
    """Per model, one dict per complete round: engine ("tract", "ort", "ort1") → median µs."""
    rounds: dict[str, dict[int, dict[str, float]]] = defaultdict(dict)
    round_number, engine = 0, None
    for line in lines:
        # A timing line first, so a model file named like an engine is still a model.
        if match := _TIMING.match(line):
            if engine is not None:
                model, median = match.group(1), float(match.group(2))
                rounds[model].setdefault(round_number, {})[engine] = median
        elif line.startswith("round "):
            round_number += 1
        elif line.lstrip().startswith("tract ("):
            engine = "tract"
        elif line.lstrip().startswith("onnxruntime "):
            engine = "ort1" if ", 1 threads" in line else "ort"
    return {
        model: [r for _, r in sorted(by_round.items()) if {"tract", "ort", "ort1"} <= r.keys()]
        for model, by_round in rounds.items()
    }


def summary(model: str, rounds: list[dict[str, float]]) -> str:
    """One line: the per-round ratios' median and range, and the best medians."""
    ratios = [r["tract"] / min(r["ort"], r["ort1"]) for r in rounds]
    best = {engine: min(r[engine] for r in rounds) for engine in ("tract", "ort", "ort1")}
    return (
        f"{model}: tract / onnxruntime per round median {statistics.median(ratios):.2f}, "
        f"range {min(ratios):.2f}-{max(ratios):.2f} over {len(rounds)} rounds; best medians "
        f"tract {best['tract']} µs, onnxruntime {best['ort']} µs (default threads) / "
        f"{best['ort1']} µs (1 thread)"
    )


def main() -> int:
    parsed = parse(sys.stdin)
    for model, rounds in parsed.items():
        if rounds:
            print(summary(model, rounds))
    if not any(parsed.values()):
        print("timing_summary: no complete round in the input", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
