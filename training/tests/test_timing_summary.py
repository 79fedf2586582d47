"""The summary of scripts/infer-vs-onnxruntime.sh, on output in the script's own words."""

from training.timing_summary import parse, summary

OUTPUT = """\
round 1
  tract (mocap-infer OnnxModel), batch 1, 20000 calls
  a.onnx: mean 40.0 µs, median 40.0 µs, p99 90.0 µs
  onnxruntime 1.32.0, batch 1, 20000 calls, default threads
  a.onnx: mean 70.0 µs, median 80.0 µs, p99 99.0 µs
  onnxruntime 1.32.0, batch 1, 20000 calls, 1 threads
  a.onnx: mean 60.0 µs, median 64.0 µs, p99 99.0 µs
round 2
  tract (mocap-infer OnnxModel), batch 1, 20000 calls
  a.onnx: mean 30.0 µs, median 30.0 µs, p99 90.0 µs
  onnxruntime 1.32.0, batch 1, 20000 calls, default threads
  a.onnx: mean 50.0 µs, median 50.0 µs, p99 99.0 µs
  onnxruntime 1.32.0, batch 1, 20000 calls, 1 threads
  a.onnx: mean 60.0 µs, median 60.0 µs, p99 99.0 µs
round 3
  tract (mocap-infer OnnxModel), batch 1, 20000 calls
  a.onnx: mean 30.0 µs, median 30.0 µs, p99 90.0 µs
"""


def test_each_round_divides_tract_by_the_faster_onnxruntime_of_that_round():
    rounds = parse(OUTPUT.splitlines())
    # Round 3 has no onnxruntime figure and is left out.
    assert rounds == {
        "a.onnx": [
            {"tract": 40.0, "ort": 80.0, "ort1": 64.0},
            {"tract": 30.0, "ort": 50.0, "ort1": 60.0},
        ]
    }
    line = summary("a.onnx", rounds["a.onnx"])
    # 40 / 64 = 0.625 and 30 / 50 = 0.6: median 0.6125, not the ratio of the best medians.
    assert "median 0.61, range 0.60-0.62 over 2 rounds" in line
    assert "best medians tract 30.0 µs, onnxruntime 50.0 µs (default threads) / 60.0 µs" in line


def test_a_model_named_like_an_engine_is_read_as_a_model():
    renamed = OUTPUT.replace("a.onnx", "onnxruntime_tract.onnx")
    assert parse(renamed.splitlines())["onnxruntime_tract.onnx"][1] == {
        "tract": 30.0,
        "ort": 50.0,
        "ort1": 60.0,
    }
