import json
import shutil

import numpy as np
import pytest

from training.dataset import Dataset, DatasetError, TestSplitError, load_split, window_indices
from training.fit import FitConfig, build_network
from training.spec import select
from training.synthetic import make_learnable_dataset, write_dataset

from .conftest import FIXTURES

RUST_DATASET = FIXTURES / "rust_dataset"
RUST_DATASET_V1 = FIXTURES / "rust_dataset_v1"


def rust_fixture_trials(dataset, version=2):
    """Recomputes the values crates/infer/tests/committed_files.rs wrote
    (``rust_dataset_fixture_matches_the_writer``; version 1: the same test before v2)."""
    spec = dataset.spec
    joints = len(spec.document["joints"])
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
        joints_ = -(t[:, None] * 0.02).astype(np.float32) - np.arange(36, dtype=np.float32) * np.float32(1e-3)
        trial = {**info, "features": features, "displacement": displacement, "joints": joints_}
        if version == 1:
            trial["valid"] = np.array([1, 1, 1, 1, 0], np.uint8)
        else:
            # Joint j: a turn of 0.1 (t + j) rad about z; written with w < 0 for odd j, which
            # the writer flips (the same rotation), so every stored w is >= 0.
            half = 0.05 * (t[:, None] + np.arange(joints)[None, :])
            baseline = np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], -1)
            trial["baseline"] = baseline.reshape(5, 4 * joints).astype(np.float32)
            trial["present"] = np.array([1, 1, 1, 1, 0], np.uint8)
            trial["valid"] = np.array([1, 1, 1, 0, 0], np.uint8)
        trials.append(trial)
    return trials


def test_a_rust_written_dataset_loads_with_the_values_rust_put_in():
    dataset = Dataset.open(RUST_DATASET, allow_test=True)
    assert dataset.version == 2 and dataset.has_baseline
    assert [t["split"] for t in dataset.manifest["trials"]] == ["train", "test"]
    assert [t["category"] for t in dataset.manifest["trials"]] == ["train", "test_cmu"]
    box = dataset.manifest["trials"][1]
    assert box["metadata"] == {"performer": "cmu_86", "mirrored": "true", "note": "Überschlag"}
    # The planner's keys are lifted to the entry's top level too.
    assert box["performer"] == "cmu_86" and box["mirrored"] == "true" and "note" not in box
    assert [t["trial_id"] for t in dataset.trials("test", "test_cmu")] == ["s01_box_0"]
    assert dataset.categories("test") == ["test_cmu"]
    for expected in rust_fixture_trials(dataset):
        tensors = dataset.load_trial(expected)
        for name in ("features", "displacement", "joints", "baseline", "present", "valid"):
            np.testing.assert_allclose(tensors[name], expected[name], rtol=1e-6, atol=1e-7, err_msg=name)
        assert np.all(tensors["baseline"].reshape(5, -1, 4)[..., 0] >= 0)
        assert expected["present_frames"] == 4 and expected["valid_frames"] == 3


def test_training_cannot_open_a_test_trial():
    dataset = Dataset.open(RUST_DATASET)  # no allow_test: the test file is not even hashed
    train, test = dataset.manifest["trials"]
    assert dataset.load_trial(train)["features"].shape[0] == 5
    with pytest.raises(TestSplitError, match="s01_box_0 is a test trial"):
        dataset.load_trial(test)
    with pytest.raises(TestSplitError):
        load_split(dataset, "test", dataset.spec, "e2e")
    with pytest.raises(DatasetError, match="split must be one of"):
        dataset.trials("unseen")


def test_a_version_1_dataset_is_read_with_its_splits_renamed_and_no_baseline():
    dataset = Dataset.open(RUST_DATASET_V1, allow_test=True)
    assert dataset.version == 1 and not dataset.has_baseline
    # v1 named them train | val | test | unseen: unseen is a test trial now.
    assert [t["split"] for t in dataset.manifest["trials"]] == ["train", "unseen"]
    assert [(e["split"], e["category"]) for e in dataset.entries.values()] == [("train", "train"), ("test", "unseen")]
    for expected in rust_fixture_trials(dataset, version=1):
        tensors = dataset.load_trial(expected)
        for name in ("features", "displacement", "joints", "valid"):
            np.testing.assert_allclose(tensors[name], expected[name], rtol=1e-6, err_msg=name)
        assert "baseline" not in tensors
        np.testing.assert_array_equal(tensors["present"], tensors["valid"])
    # The test trial is guarded in version 1 too.
    with pytest.raises(TestSplitError):
        Dataset.open(RUST_DATASET_V1).load_trial(dataset.manifest["trials"][1])
    # An absolute network trains on it; a residual one needs the baseline, and says so.
    train = load_split(dataset, "train", dataset.spec, "e2e")
    assert train.baseline is None and len(train) == 4
    build_network(train, FitConfig(layers=1, width=4))
    with pytest.raises(ValueError, match="baseline tensor"):
        build_network(train, FitConfig(layers=1, width=4, form="residual"))
    with pytest.raises(DatasetError, match="format version 1"):
        train.baselines()


def test_an_unknown_format_version_is_refused(tmp_path):
    shutil.copytree(RUST_DATASET, tmp_path / "copy")
    path = tmp_path / "copy" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["format_version"] = 3
    path.write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="v3.*expected 'mocap-dataset' v1 or v2"):
        Dataset.open(tmp_path / "copy")


def test_the_python_writer_reproduces_the_rust_dataset_byte_for_byte(tmp_path):
    dataset = Dataset.open(RUST_DATASET, allow_test=True)
    trials = [{**t, **dataset.load_trial(t)} for t in dataset.manifest["trials"]]
    # As Rust was given them: odd joints' baselines with w < 0 (the writer flips them).
    for trial in trials:
        quats = trial["baseline"].reshape(5, -1, 4)
        quats[:, 1::2] *= -1
    manifest_hash = write_dataset(tmp_path, dataset.spec, trials)
    assert manifest_hash == dataset.hash
    assert (tmp_path / "manifest.json").read_bytes() == (RUST_DATASET / "manifest.json").read_bytes()
    for trial in dataset.manifest["trials"]:
        assert (tmp_path / trial["file"]).read_bytes() == (RUST_DATASET / trial["file"]).read_bytes()


def test_tampering_is_detected(tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(RUST_DATASET, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["trials"][0]["split"] = "validation"
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match="manifest_hash"):
        Dataset.open(copy)
    shutil.copy(RUST_DATASET / "manifest.json", copy / "manifest.json")
    for file in ("s01_walk_0.safetensors", "s01_box_0.safetensors"):
        data = bytearray((copy / file).read_bytes())
        data[-1] ^= 1
        (copy / file).write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="s01_walk_0.safetensors: content does not match"):
        Dataset.open(copy)
    shutil.copy(RUST_DATASET / "s01_walk_0.safetensors", copy)
    # A damaged test file is found by evaluation, which opens it; training never reads it.
    Dataset.open(copy)
    with pytest.raises(DatasetError, match="s01_box_0.safetensors: content does not match"):
        Dataset.open(copy, allow_test=True)


def test_windows_repeat_the_oldest_frame_at_the_start():
    assert window_indices(4, 3).tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3]]


def test_splits_keep_trials_whole_and_windows_inside_their_trial(tmp_path, full_spec):
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none", window=5)
    make_learnable_dataset(
        tmp_path, full_spec,
        trials_per_split={
            "train": 3, "validation": 1, ("validation", "validation_garment"): 1,
            "test": 1, ("test", "test_subjects"): 1, ("test", "test_cmu"): 1,
        },
        frames=30, invalid_every=9,
    )
    dataset = Dataset.open(tmp_path, allow_test=True)
    assert dataset.categories("validation") == ["validation", "validation_garment"]
    assert dataset.categories("test") == ["test_seen", "test_subjects", "test_cmu"]
    seen_trials = {}
    for name in ("train", "validation", "test"):
        split = load_split(dataset, name, spec, "e2e")
        assert split.categories == [dataset.entries[t]["category"] for t in split.trial_ids]
        for trial in split.trial_ids:
            assert trial not in seen_trials, f"{trial} in {seen_trials.get(trial)} and {name}"
            seen_trials[trial] = name
        # Every window lies inside the trial of its current frame, in order.
        starts = np.cumsum([0] + [30] * len(split.trial_ids))
        owner_start = starts[split.sample_trials]
        assert np.all(split.windows >= owner_start[:, None])
        assert np.all(split.windows <= split.sample_frames[:, None])
        assert np.all(np.diff(split.windows, axis=1) >= 0)
        # A window touching an absent frame (every 9th) is dropped.
        local = split.windows - owner_start[:, None]
        assert not np.any((local + 1) % 9 == 0)
        assert split.inputs().shape == (len(split), 5 * len(spec.channels))
        assert split.baselines().shape == (len(split), 48)
    assert {t["trial_id"]: t["split"] for t in dataset.manifest["trials"]} == seen_trials
    one = load_split(dataset, "test", spec, "e2e", category="test_cmu")
    assert one.trial_ids == ["test_cmu_00"]


def test_present_decides_usable_windows_and_runs_valid_decides_samples(tmp_path, full_spec):
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none", window=3)
    rng = np.random.default_rng(0)
    joints = len(spec.document["joints"])

    def trial(trial_id, present, valid):
        frames = len(valid)
        return {
            "trial_id": trial_id, "subject": "s01", "motion": "m", "preset": "loose", "seed": 1,
            "split": "train",
            "features": rng.normal(size=(frames, len(spec.channels))),
            "displacement": np.zeros((frames, len(spec.outputs("displacement")))),
            "joints": np.zeros((frames, 3 * joints)),
            "baseline": np.tile([1.0, 0, 0, 0], (frames, joints)),
            "present": np.array(present), "valid": np.array(valid),
        }

    # Frame 4 is absent; frame 7 present (a held-free reading) but not a target.
    a = trial("a", [1, 1, 1, 1, 0, 1, 1, 1, 1, 1], [1, 1, 1, 1, 0, 1, 1, 0, 1, 1])
    write_dataset(tmp_path, spec, [a, trial("b", [1] * 3, [1] * 3)])
    split = load_split(Dataset.open(tmp_path), "train", spec, "e2e")
    # Frames 4..6 have frame 4 in their 3-frame window.
    assert np.flatnonzero(split.usable).tolist() == [0, 1, 2, 3, 7, 8, 9, 10, 11, 12]
    assert split.sample_frames.tolist() == [0, 1, 2, 3, 8, 9, 10, 11, 12]
    # Runs end at an unusable frame and at a trial's end, even when the next trial's
    # first frame is usable.
    assert split.runs() == [(0, 4), (7, 10), (10, 13)]
    np.testing.assert_array_equal(split.frame_inputs(np.array([10]))[0], split.frames[[10, 10, 10]].ravel())


def test_the_pool_counts_trials_frames_and_augmentation_by_garment_and_source(tmp_path, full_spec):
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none", window=3)
    joints = len(spec.document["joints"])

    def trial(trial_id, split, preset, frames, metadata):
        return {
            "trial_id": trial_id, "subject": "s01", "motion": "walking", "preset": preset, "seed": 1,
            "split": split, "metadata": metadata,
            "features": np.zeros((frames, len(spec.channels))),
            "displacement": np.zeros((frames, len(spec.outputs("displacement")))),
            "joints": np.zeros((frames, 3 * joints)),
            "baseline": np.tile([1.0, 0, 0, 0], (frames, joints)),
            "present": np.ones(frames), "valid": np.ones(frames),
        }

    write_dataset(tmp_path, spec, [
        trial("a", "train", "tight", 5, {"source": "bvh", "mirrored": "true", "time_warp": "0.9"}),
        trial("b", "train", "tight", 7, {"source": "bvh", "mirrored": "false", "time_warp": "1.1"}),
        trial("c", "train", "loose", 3, {"source": "pattern", "mirrored": "true", "time_warp": "1.2"}),
        # No recorded source (a dataset of an older exporter): its motion names it.
        trial("d", "validation", "loose", 4, {}),
        # Not augmented: the exporter records mirrored false and a warp of 1.
        trial("e", "validation", "loose", 2, {"source": "cmu", "mirrored": "false", "time_warp": "1"}),
    ])
    dataset = Dataset.open(tmp_path)
    assert dataset.pool("train") == [
        {"preset": "loose", "source": "pattern", "trials": 1, "frames": 3, "mirrored": 1, "warped": 1},
        {"preset": "tight", "source": "bvh", "trials": 2, "frames": 12, "mirrored": 1, "warped": 2},
    ]
    assert dataset.pool("validation") == [
        {"preset": "loose", "source": "cmu", "trials": 1, "frames": 2, "mirrored": 0, "warped": 0},
        {"preset": "loose", "source": "walking", "trials": 1, "frames": 4, "mirrored": 0, "warped": 0},
    ]


def test_the_hold_outs_name_the_subjects_performers_held_out_takes_and_garments_of_each_category(tmp_path, full_spec):
    """The card's hold-outs come from the manifest alone: subjects as ranges, CMU performers,
    the whole takes of training performers that a non-training split holds, garment families."""
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none", window=3)
    joints = len(spec.document["joints"])

    def trial(trial_id, split, category, subject, motion, family, performer=None):
        metadata = {"garment_family": family, **({"performer": performer} if performer else {})}
        return {
            "trial_id": trial_id, "subject": str(subject), "motion": motion, "preset": "loose", "seed": 1,
            "split": split, "category": category, "metadata": metadata,
            "features": np.zeros((2, len(spec.channels))),
            "displacement": np.zeros((2, len(spec.outputs("displacement")))),
            "joints": np.zeros((2, 3 * joints)),
            "baseline": np.tile([1.0, 0, 0, 0], (2, joints)),
            "present": np.ones(2), "valid": np.ones(2),
        }

    write_dataset(tmp_path, spec, [
        trial("a", "train", "train", 1, "bvh:001_01", "regular", "001"),
        trial("b", "train", "train", 2, "walking", "shell"),
        trial("c", "train", "train", 3, "walking", "regular"),
        trial("d", "validation", "validation", 97, "bvh:001_14", "regular", "001"),
        trial("e", "validation", "validation", 98, "bvh:003_01", "regular", "003"),
        trial("f", "test", "test_cmu", 109, "bvh:002_01", "regular", "002"),
        trial("g", "test", "test_garment", 110, "walking", "workwear"),
    ])
    rows = Dataset.open(tmp_path).holdouts()
    assert rows == [
        {"category": "train", "subjects": "1–3", "performers": ["001"], "takes_of_training_performers": [],
         "garment_families": ["regular", "shell"]},
        {"category": "validation", "subjects": "97–98", "performers": ["001", "003"],
         "takes_of_training_performers": ["001_14"], "garment_families": ["regular"]},
        {"category": "test_cmu", "subjects": "109", "performers": ["002"], "takes_of_training_performers": [],
         "garment_families": ["regular"]},
        {"category": "test_garment", "subjects": "110", "performers": [], "takes_of_training_performers": [],
         "garment_families": ["workwear"]},
    ]
