"""onnxruntime's per-call time on the models the Rust ``infer`` bench runs, for comparison.

    .venv/bin/python -m training.bench_onnxruntime [--calls 20000] [--threads N] [MODEL.onnx ...]

Batch 1, one session per model, onnxruntime's default CPU threading (or ``--threads``
intra-op threads), after a warm-up; prints the mean,
median and p99 per call in µs (numbers only, no assertion). Without MODEL, the paper-sized
fixtures of ``cargo bench -p mocap-infer --bench infer``; a shipped model
(``models/e2e_default_13.onnx``) is fed every input it has (the window, the baseline's
joint rotations), as its ``batched/<file>/1`` case in that bench.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np
import onnxruntime

from .make_fixtures import FIXTURES


def time_model(path, calls: int, threads: int = 0) -> dict[str, float]:
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads  # 0: onnxruntime's default
    session = onnxruntime.InferenceSession(
        str(path), sess_options=options, providers=["CPUExecutionProvider"]
    )
    rng = np.random.default_rng(0)
    feeds = {
        i.name: rng.normal(size=(1, i.shape[1])).astype(np.float32) for i in session.get_inputs()
    }
    for _ in range(1000):
        session.run(None, feeds)
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter_ns()
        session.run(None, feeds)
        times[i] = (time.perf_counter_ns() - start) / 1e3
    return {"mean": times.mean(), "median": np.median(times), "p99": np.percentile(times, 99)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.bench_onnxruntime")
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument(
        "--threads", type=int, default=0, help="intra-op threads (default: onnxruntime's)"
    )
    parser.add_argument("models", nargs="*", help="ONNX files (default: the paper-sized fixtures)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    threads = args.threads or "default"
    print(f"onnxruntime {onnxruntime.__version__}, batch 1, {args.calls} calls, {threads} threads")
    models = [pathlib.Path(m) for m in args.models] or [
        FIXTURES / f"paper_{output}.onnx" for output in ("e2e", "hybrid")
    ]
    for path in models:
        if not path.is_file():
            print(f"python -m training.bench_onnxruntime: no model file {path}", file=sys.stderr)
            return 2
        figures = time_model(path, args.calls, args.threads)
        print(f"{path.name}: " + ", ".join(f"{k} {v:.1f} µs" for k, v in figures.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
