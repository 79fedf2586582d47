import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import onnxruntime
import pytest
import torch

from training import export, model
from training.dataset import Dataset, load_split
from training.fit import FitConfig, build_network, fit
from training.spec import FeatureSpec, select
from training.synthetic import make_learnable_dataset
from training.train import main as train_main

from .conftest import REPO


@pytest.fixture(scope="module")
def small(tmp_path_factory, full_spec):
    root = tmp_path_factory.mktemp("small")
    make_learnable_dataset(root, full_spec, trials_per_split={"train": 3, "validation": 1, "test": 1}, frames=60)
    return root


def test_onnxruntime_on_the_export_equals_pytorch_and_carries_the_metadata(small, tmp_path):
    dataset = Dataset.open(small)
    spec = select(dataset.spec, imus_per_segment=1, orientation="none", window=4)
    train, val = (load_split(dataset, name, spec, "hybrid") for name in ("train", "validation"))
    result = fit(train, val, FitConfig(layers=2, width=32, epochs=2, progress=False))
    path = tmp_path / "hybrid.onnx"
    export.export_onnx(
        result.model, spec, "hybrid", path,
        manifest_hash=dataset.hash, validation={"validation": {"mae_deg": 1.5}}, command="python -m training.train --x",
    )
    inputs = val.inputs()  # raw features: the normalisation runs inside the graph
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (onnx_out,) = session.run(None, {export.INPUT_NAME: inputs})
    with torch.no_grad():
        torch_out, gate = result.model(torch.from_numpy(inputs))
    assert gate is None
    torch_out = torch_out.numpy()
    assert onnx_out.shape == (len(val), len(spec.outputs("displacement")))
    np.testing.assert_allclose(onnx_out, torch_out, rtol=0, atol=1e-5)
    assert [o.name for o in session.get_outputs()] == ["displacement"]
    assert [i.name for i in session.get_inputs()] == ["features"]

    metadata = export.read_metadata(path)
    assert metadata[export.KEY_SPEC_HASH] == spec.hash
    assert FeatureSpec.from_json(metadata[export.KEY_SPEC_JSON]) == spec
    assert metadata[export.KEY_SPEC_VERSION] == "1"
    assert metadata[export.KEY_SKELETON] == "default_13"
    assert metadata[export.KEY_WINDOW] == "4"
    assert metadata[export.KEY_OUTPUT_KIND] == "displacement"
    assert metadata[export.KEY_EULER] == "intrinsic_zyx_rad"
    assert metadata[export.KEY_MANIFEST_HASH] == dataset.hash
    assert json.loads(metadata[export.KEY_VALIDATION]) == {"validation": {"mae_deg": 1.5}}
    assert metadata[export.KEY_COMMAND] == "python -m training.train --x"
    assert metadata[export.KEY_ARCHITECTURE] == "mlp 2x32"
    # An absolute stateless model has none of the residual / recurrent IO keys.
    for key in (export.KEY_GATE, export.KEY_BASELINE_INPUT, export.KEY_STATE_LEN):
        assert key not in metadata


def test_the_cli_trains_exports_and_writes_a_model_card(small, tmp_path, capsys):
    out = tmp_path / "e2e_tiny.onnx"
    argv = ["--data", str(small), "--output", "e2e", "--out", str(out), "--layers", "1", "--width", "16",
            "--window", "3", "--imus", "1", "--ir", "off", "--orientation", "none", "--epochs", "3"]
    assert train_main(argv) == 0
    printed = capsys.readouterr().out
    assert "epoch   1: train loss" in printed and "val MAE" in printed
    assert "validation (baseline): MAE" in printed
    metadata = export.read_metadata(out)
    assert metadata[export.KEY_OUTPUT_KIND] == "joints"
    validation = json.loads(metadata[export.KEY_VALIDATION])
    assert set(validation) == {"validation", "best_epoch"} and validation["validation"]["samples"] == 60
    assert metadata[export.KEY_COMMAND] == "python -m training.train " + " ".join(argv)
    assert json.loads(metadata[export.KEY_SPEC_JSON])["ir"] is False
    card = out.with_suffix(".md").read_text()
    assert metadata[export.KEY_COMMAND] in card
    assert metadata[export.KEY_SPEC_HASH] in card
    assert "| validation | 60 |" in card and "| validation (baseline) | 60 |" in card
    metrics = card.split("## Metrics", 1)[1]
    assert "| train |" in metrics and "| test" not in metrics
    # The hold-outs name the test categories from the manifest alone.
    assert "### Hold-outs" in card and "| test_seen |" in card.split("## Metrics", 1)[0]
    assert "form `absolute`" in card and "An MLP" in card
    # The motion pool: the small set's trials are all loose synthetic motion, unaugmented.
    dataset = Dataset.open(small)
    for split in ("train", "validation"):
        trials = dataset.trials(split)
        frames = sum(t["frames"] for t in trials)
        assert f"| {split} | loose | synthetic | {len(trials)} | {frames} | 0 | 0 |" in card


def test_bad_arguments_are_one_line_errors(small, tmp_path, capsys):
    argv = ["--data", str(small), "--output", "e2e", "--out", str(tmp_path / "x.onnx"), "--imus", "3"]
    assert train_main(argv) == 2
    assert capsys.readouterr().err.startswith("error: cannot select 3 IMUs")


def test_sigint_stops_training_and_exports_the_best_model(small, tmp_path):
    out = tmp_path / "interrupted.onnx"
    command = [sys.executable, "-m", "training.train", "--data", str(small), "--output", "e2e",
               "--out", str(out), "--layers", "1", "--width", "8", "--epochs", "100000", "--patience", "100000"]
    # A shell that starts jobs in the background (`cmd &`) ignores SIGINT in them, and
    # Python then leaves it ignored: give the trainer the default disposition a terminal has.
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"},
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for line in process.stdout:
            if line.startswith("epoch   2:"):
                process.send_signal(signal.SIGINT)
                break
        stdout, stderr = process.communicate(timeout=300)
    finally:
        process.kill()
    assert process.returncode == 0, stderr
    assert "keeping the best model so far" in stdout
    assert out.exists() and "interrupted by the user" in out.with_suffix(".md").read_text()


def test_a_gated_gru_exports_as_one_step_that_onnxruntime_runs_as_pytorch_does(small, tmp_path):
    dataset = Dataset.open(small)
    spec = select(dataset.spec, imus_per_segment=1, ir=False, orientation="none", window=2)
    train = load_split(dataset, "train", spec, "e2e")
    config = FitConfig(architecture="gru", form="gated", baseline_input=True, layers=2, width=8)
    model = build_network(train, config)
    # Weights far from the zero-initialised heads, so every output carries the graph.
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.copy_(torch.randn(parameter.shape, generator=generator) * 0.5)
    model.eval()
    path = tmp_path / "gated_gru.onnx"
    export.export_onnx(model, spec, "e2e", path, manifest_hash=dataset.hash,
                       validation={"validation": {"mae_deg": 1.0}}, command="test")
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["features", "baseline", "state"]
    assert [o.name for o in session.get_outputs()] == ["residual", "gate", "state_next"]

    # One step, a batch of frames from random states.
    frames = np.arange(0, len(train.frames), 7)
    features = train.frame_inputs(frames)
    baseline = train.baseline[frames]
    state = np.random.default_rng(1).normal(0, 0.5, (len(frames), 16)).astype(np.float32)
    got = session.run(None, {"features": features, "baseline": baseline, "state": state})
    with torch.no_grad():
        want = model.step(*(torch.from_numpy(a) for a in (features, baseline, state)))
    assert [g.shape for g in got] == [(len(frames), 36), (len(frames), 12), (len(frames), 16)]
    for name, g, w in zip(("main", "gate", "state_next"), got, want):
        np.testing.assert_allclose(g, w.numpy(), rtol=0, atol=1e-5, err_msg=name)

    # Streamed at batch 1 (as the estimator runs it), state_next fed back as the next
    # state, from zero: the same as PyTorch's sequence over the run.
    start, end = train.runs()[0]
    run = np.arange(start, end)
    state = np.zeros((1, 16), np.float32)
    mains, gates = [], []
    for t in run:
        main, gate, state = session.run(None, {"features": train.frame_inputs(run[t - start : t - start + 1]),
                                               "baseline": train.baseline[[t]], "state": state})
        mains.append(main[0])
        gates.append(gate[0])
    with torch.no_grad():
        main, gate, _ = model.sequence(torch.from_numpy(train.frame_inputs(run))[None],
                                       torch.from_numpy(train.baseline[run])[None])
    np.testing.assert_allclose(np.array(mains), main[0].numpy(), rtol=0, atol=1e-5)
    np.testing.assert_allclose(np.array(gates), gate[0].numpy(), rtol=0, atol=1e-5)

    metadata = export.read_metadata(path)
    assert metadata[export.KEY_OUTPUT_KIND] == "joint_residual"
    assert metadata[export.KEY_GATE] == "joint_logit"
    assert metadata[export.KEY_STATE_LEN] == "16"
    assert metadata[export.KEY_BASELINE_INPUT] == "q_parent_child_wxyz"
    assert metadata[export.KEY_ARCHITECTURE] == "gru 2x8"
    assert metadata[export.KEY_WINDOW] == "2"


def assert_export_scores_as_recorded(out, data, output: str, form: str):
    """onnxruntime on the exported graph, its answer made as the estimator makes it (composed
    with the baseline for the residual forms), scores the validation split as training
    recorded in the metadata."""
    metadata = export.read_metadata(out)
    spec = FeatureSpec.from_json(metadata[export.KEY_SPEC_JSON])
    val = load_split(Dataset.open(data), "validation", spec, output)
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    feeds = {"features": val.inputs()}
    if metadata.get(export.KEY_BASELINE_INPUT):
        feeds["baseline"] = val.baselines()
    outputs = [torch.from_numpy(o) for o in session.run(None, feeds)]
    gate = outputs[1] if form == "gated" else None
    baseline = torch.from_numpy(val.baselines()) if form != "absolute" else None
    answer = model.answer(outputs[0], gate, baseline, form)
    recorded = json.loads(metadata[export.KEY_VALIDATION])["validation"]
    scored = model.angle_metrics(answer.numpy(), val.outputs())
    assert scored["samples"] == recorded["samples"] == len(val)
    assert scored["mae_deg"] == pytest.approx(recorded["mae_deg"], abs=1e-3)


def test_the_cli_trains_and_exports_a_gated_network_whose_export_scores_as_trained(small, tmp_path, capsys):
    out = tmp_path / "gated.onnx"
    argv = ["--data", str(small), "--output", "e2e", "--out", str(out), "--layers", "1", "--width", "16",
            "--window", "2", "--imus", "1", "--ir", "off", "--orientation", "none", "--epochs", "3",
            "--form", "gated", "--baseline-input", "--gate-bias", "-1", "--loss", "geodesic", "--quiet"]
    assert train_main(argv) == 0
    assert "validation: MAE" in capsys.readouterr().out
    metadata = export.read_metadata(out)
    assert metadata[export.KEY_OUTPUT_KIND] == "joint_residual"
    assert metadata[export.KEY_GATE] == "joint_logit"
    assert metadata[export.KEY_BASELINE_INPUT] == "q_parent_child_wxyz"
    assert export.KEY_STATE_LEN not in metadata
    card = out.with_suffix(".md").read_text()
    assert "form `gated`" in card and "σ(c_j)" in card and "geodesic" in card
    assert "initial gate logit -1.0" in card and "| validation (baseline) |" in card

    # The exported graph, composed with the baseline as the estimator composes it,
    # scores what training recorded in the metadata.
    assert_export_scores_as_recorded(out, small, "e2e", "gated")


def test_a_local_gated_network_exports_and_onnxruntime_runs_it_as_pytorch_does(small, tmp_path):
    out = tmp_path / "local.onnx"
    argv = ["--data", str(small), "--output", "e2e", "--out", str(out), "--layers", "2", "--width", "16",
            "--window", "3", "--imus", "1", "--ir", "on", "--architecture", "local", "--form", "gated",
            "--baseline-input", "--epochs", "2", "--quiet"]
    assert train_main(argv) == 0
    metadata = export.read_metadata(out)
    assert metadata[export.KEY_ARCHITECTURE] == "local 2x16"
    assert metadata[export.KEY_OUTPUT_KIND] == "joint_residual"
    assert "- local: one MLP of 2 dense layers × 16 units" in out.with_suffix(".md").read_text()
    assert_export_scores_as_recorded(out, small, "e2e", "gated")


def test_a_local_hybrid_answers_each_imu_from_its_segment_and_the_one_above(small, tmp_path):
    """The hybrid's local units are segments: a segment's displacement moves with its own
    and its parent's channels only, and the export runs in onnxruntime as in PyTorch."""
    out = tmp_path / "local_hybrid.onnx"
    argv = ["--data", str(small), "--output", "hybrid", "--out", str(out), "--layers", "1", "--width", "8",
            "--window", "2", "--imus", "1", "--ir", "on", "--architecture", "local", "--baseline-input",
            "--epochs", "1", "--quiet"]
    assert train_main(argv) == 0
    metadata = export.read_metadata(out)
    assert metadata[export.KEY_OUTPUT_KIND] == "displacement"
    assert metadata[export.KEY_BASELINE_INPUT] == "q_parent_child_wxyz"
    spec = FeatureSpec.from_json(metadata[export.KEY_SPEC_JSON])
    val = load_split(Dataset.open(small), "validation", spec, "hybrid")
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    x, b = val.inputs(), val.baselines()
    (ours,) = session.run(None, {"features": x, "baseline": b})
    moved = x.copy()
    channels = len(spec.channels)
    for t in range(2):
        for c, name in enumerate(spec.channels):
            if name.startswith("left_forearm."):
                moved[:, t * channels + c] += 3.0
    (after,) = session.run(None, {"features": moved, "baseline": b})
    changed = np.abs(after - ours).reshape(len(x), 13, 3).max(axis=(0, 2))
    segments = spec.document["segments"]
    # The forearm's own unit and its child's (the hand reads the forearm as its parent).
    assert {segments[i] for i in np.flatnonzero(changed > 0)} == {"left_forearm", "left_hand"}
    assert_export_scores_as_recorded(out, small, "hybrid", "absolute")


def test_a_residual_form_for_the_hybrid_is_a_one_line_error(small, tmp_path, capsys):
    out = tmp_path / "x.onnx"
    argv = ["--data", str(small), "--output", "hybrid", "--out", str(out), "--form", "gated"]
    assert train_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --form gated is for end-to-end networks") and err.count("\n") == 1
    assert not out.exists()


def test_training_never_opens_the_test_split(small, tmp_path):
    data = tmp_path / "no_test"
    shutil.copytree(small, data)
    dataset = Dataset.open(data)
    tests = dataset.trials("test")
    assert tests
    for trial in tests:
        (data / trial["file"]).unlink()
    out = tmp_path / "gru.onnx"
    argv = ["--data", str(data), "--output", "e2e", "--out", str(out), "--layers", "1", "--width", "8",
            "--window", "2", "--imus", "1", "--ir", "off", "--orientation", "none", "--epochs", "2",
            "--architecture", "gru", "--form", "residual", "--sequence-length", "16", "--batch-size", "4",
            "--quiet"]
    assert train_main(argv) == 0
    metadata = export.read_metadata(out)
    assert metadata[export.KEY_OUTPUT_KIND] == "joint_residual" and metadata[export.KEY_STATE_LEN] == "8"
    card = out.with_suffix(".md").read_text()
    assert "train 3 trials, validation 1 trials" in card and "GRU" in card
