"""onnxruntime's per-call time on the models the Rust ``infer`` bench runs, for comparison.

    .venv/bin/python -m training.bench_onnxruntime [--calls 20000]

Batch 1, one session per model, default CPU threading, after a warm-up; prints the mean,
median and p99 per call in µs (numbers only, no assertion).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import onnxruntime

from .make_fixtures import FIXTURES


def time_model(path, calls: int) -> dict[str, float]:
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    width = session.get_inputs()[0].shape[1]
    x = np.random.default_rng(0).normal(size=(1, width)).astype(np.float32)
    for _ in range(1000):
        session.run(None, {name: x})
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter_ns()
        session.run(None, {name: x})
        times[i] = (time.perf_counter_ns() - start) / 1e3
    return {"mean": times.mean(), "median": np.median(times), "p99": np.percentile(times, 99)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.bench_onnxruntime")
    parser.add_argument("--calls", type=int, default=20000)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    print(f"onnxruntime {onnxruntime.__version__}, batch 1, {args.calls} calls")
    for output in ("e2e", "hybrid"):
        figures = time_model(FIXTURES / f"paper_{output}.onnx", args.calls)
        print(f"paper_{output}.onnx: " + ", ".join(f"{k} {v:.1f} µs" for k, v in figures.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
