import json
import shutil

import numpy as np
import pytest

from training.dataset import Dataset, DatasetError, load_split, window_indices
from training.spec import select
from training.synthetic import make_learnable_dataset, write_dataset

from .conftest import FIXTURES

RUST_DATASET = FIXTURES / "rust_dataset"


def rust_fixture_trials(dataset):
    """Recomputes the values crates/infer/tests/committed_files.rs wrote."""
    spec = dataset.spec
    trials = []
    for number, info in enumerate(dataset.manifest["trials"]):
        t = 10 * number + np.arange(5, dtype=np.float64)
        features = np.zeros((5, len(spec.channels)), np.float32)
        for column, name in enumerate(spec.channels):
            segment, *rest = name.split(".")
            field = ".".join(rest)
            imu = spec.document["segments"].index(segment) * 2 + (field.startswith("imu1") and 1 or 0)
            values = {
                "acc.x": t, "acc.y": np.full(5, imu), "acc.z": np.full(5, 9.5),
                "gyr.x": 0, "gyr.y": 0, "gyr.z": 0,
                "mag.x": 0.0, "mag.y": 20.0, "mag.z": -45.0, "temp": 25.0,
            }
            if field == "ir":
                ir = spec.document["segments"].index(segment) + 0.5
                features[:, column] = np.where(np.arange(5) == 2, spec.document["ir_fill_mm"], ir)
            else:
                features[:, column] = values[field.split(".", 1)[1]]
        displacement = (t[:, None] * 0.01).astype(np.float32) + np.arange(78, dtype=np.float32) * np.float32(1e-3)
        joints = -(t[:, None] * 0.02).astype(np.float32) - np.arange(36, dtype=np.float32) * np.float32(1e-3)
        valid = np.array([1, 1, 1, 1, 0], np.uint8)
        trials.append({**info, "features": features, "displacement": displacement, "joints": joints, "valid": valid})
    return trials


def test_a_rust_written_dataset_loads_with_the_values_rust_put_in():
    dataset = Dataset.open(RUST_DATASET)
    assert [t["split"] for t in dataset.manifest["trials"]] == ["train", "unseen"]
    for expected in rust_fixture_trials(dataset):
        tensors = dataset.load_trial(expected)
        for name in ("features", "displacement", "joints", "valid"):
            np.testing.assert_allclose(tensors[name], expected[name], rtol=1e-6, err_msg=name)


def test_the_python_writer_reproduces_the_rust_dataset_byte_for_byte(tmp_path):
    dataset = Dataset.open(RUST_DATASET)
    trials = [{**t, **dataset.load_trial(t)} for t in dataset.manifest["trials"]]
    manifest_hash = write_dataset(tmp_path, dataset.spec, trials)
    assert manifest_hash == dataset.hash
    for trial in dataset.manifest["trials"]:
        assert (tmp_path / trial["file"]).read_bytes() == (RUST_DATASET / trial["file"]).read_bytes()


def test_tampering_is_detected(tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(RUST_DATASET, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["trials"][0]["split"] = "test"
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="manifest_hash"):
        Dataset.open(copy)
    shutil.copy(RUST_DATASET / "manifest.json", copy / "manifest.json")
    data = bytearray((copy / "s01_box_0.safetensors").read_bytes())
    data[-1] ^= 1
    (copy / "s01_box_0.safetensors").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="does not match"):
        Dataset.open(copy)


def test_windows_repeat_the_oldest_frame_at_the_start():
    assert window_indices(4, 3).tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3]]


def test_splits_keep_trials_whole_and_windows_inside_their_trial(tmp_path, full_spec):
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none", window=5)
    make_learnable_dataset(
        tmp_path, full_spec, trials_per_split={"train": 3, "val": 2, "test": 2, "unseen": 1},
        frames=30, invalid_every=9,
    )
    dataset = Dataset.open(tmp_path)
    seen_trials = {}
    for name in ("train", "val", "test", "unseen"):
        split = load_split(dataset, name, spec, "e2e")
        for trial in split.trial_ids:
            assert trial not in seen_trials, f"{trial} in {seen_trials.get(trial)} and {name}"
            seen_trials[trial] = name
        # Every window lies inside the trial of its current frame, in order.
        starts = np.cumsum([0] + [30] * len(split.trial_ids))
        owner_start = starts[split.sample_trials]
        assert np.all(split.windows >= owner_start[:, None])
        assert np.all(split.windows <= split.sample_frames[:, None])
        assert np.all(np.diff(split.windows, axis=1) >= 0)
        # A window touching an invalid frame (every 9th) is dropped.
        local = split.windows - owner_start[:, None]
        assert not np.any((local + 1) % 9 == 0)
        assert split.inputs().shape == (len(split), 5 * len(spec.channels))
    assert {t["trial_id"]: t["split"] for t in dataset.manifest["trials"]} == seen_trials
