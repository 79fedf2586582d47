"""Reads the dataset format that ``mocapd dataset`` writes (``mocap_infer::DatasetWriter``).

``DIR/manifest.json`` embeds the feature spec and lists the trials with their split
(``train | validation | test``), category and recording metadata;
``DIR/<trial_id>.safetensors`` holds, one frame per row (not windowed): f32 ``features``
[frames, channels_per_frame], f32 ``displacement`` [frames, imus*3], f32 ``joints``
[frames, joints*3], f32 ``baseline`` [frames, joints*4] (the baseline estimator's
``q_parent_child``, w ≥ 0), u8 ``present`` [frames] (every sensor real) and u8 ``valid``
[frames] (a target). Version 1 files (no ``baseline``/``present``, splits
``train | val | test | unseen``) are still read: ``val`` becomes ``validation``, ``test``
and ``unseen`` become ``test`` (categories ``test_seen`` and ``unseen``), ``present`` is
``valid``; residual models need version 2.

Windows are assembled here, at load time, within each trial: frame t's window holds frames
max(t - n + 1 + i, 0) for i in 0..n, oldest first, so a trial's first frame is repeated
until the window fills, exactly as ``mocap_infer::ContextWindow`` does at start-up. A
frame is *usable* when every frame of its window is present (the estimator trusts the
network there) and a *sample* when it is usable and valid. A recurrent model runs over
*runs*: maximal stretches of usable frames within a trial, each from a zero state, as the
estimator restarts its state after a gap.

Training never opens a test trial: :meth:`Dataset.open` refuses to hash or load one
unless ``allow_test=True`` (evaluation tools only).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from safetensors.numpy import load

from .spec import FeatureSpec, canonical_json, sha256_hex

MANIFEST_FILE = "manifest.json"
FORMAT = "mocap-dataset"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
SPLITS = ("train", "validation", "test")
TARGET_TENSOR = {"hybrid": "displacement", "e2e": "joints"}
# Version 1's split names, as version 2 reads them: (split, category).
V1_SPLITS = {
    "train": ("train", "train"),
    "val": ("validation", "validation"),
    "test": ("test", "test_seen"),
    "unseen": ("test", "unseen"),
}


class DatasetError(ValueError):
    """A dataset folder that does not match its manifest or the format."""


class TestSplitError(DatasetError):
    """A test trial was opened by code that must never see one (training)."""

    __test__ = False  # not a pytest test class


def manifest_hash(manifest: dict) -> str:
    """SHA-256 of the canonical JSON of the manifest without its ``manifest_hash`` key."""
    body = {k: v for k, v in manifest.items() if k != "manifest_hash"}
    return sha256_hex(canonical_json(body))


@dataclass
class Dataset:
    root: Path
    manifest: dict
    spec: FeatureSpec
    allow_test: bool = False
    # Per trial id: the trial entry as version 2 reads it (split, category normalised).
    entries: dict = field(default_factory=dict)

    @classmethod
    def open(cls, root: str | Path, verify_files: bool = True, *, allow_test: bool = False) -> "Dataset":
        """Reads and checks the manifest, and (``verify_files``) the hash of every trial
        file it may load: test trials only with ``allow_test``."""
        root = Path(root)
        path = root / MANIFEST_FILE
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError as error:
            raise DatasetError(f"{path} does not exist") from error
        version = manifest.get("format_version")
        if manifest.get("format") != FORMAT or version not in READABLE_VERSIONS:
            raise DatasetError(
                f"{path}: format {manifest.get('format')!r} v{version!r}, expected {FORMAT!r} "
                f"v{' or v'.join(map(str, READABLE_VERSIONS))}"
            )
        found = manifest_hash(manifest)
        if manifest.get("manifest_hash") != found:
            raise DatasetError(
                f"{path}: manifest_hash is {manifest.get('manifest_hash')!r} but the manifest "
                f"hashes to {found}"
            )
        spec = FeatureSpec.from_document(manifest["feature_spec"])
        if spec.hash != manifest["feature_spec_hash"]:
            raise DatasetError(
                f"{path}: feature_spec_hash {manifest['feature_spec_hash']} != {spec.hash}"
            )
        ids = [t["trial_id"] for t in manifest["trials"]]
        if len(set(ids)) != len(ids):
            raise DatasetError(f"{path}: a trial id appears twice")
        entries = {}
        for trial in manifest["trials"]:
            entry = dict(trial)
            if version == 1:
                if trial["split"] not in V1_SPLITS:
                    raise DatasetError(f"trial {trial['trial_id']}: unknown split {trial['split']!r}")
                entry["split"], entry["category"] = V1_SPLITS[trial["split"]]
                entry.setdefault("metadata", {})
            elif trial["split"] not in SPLITS:
                raise DatasetError(f"trial {trial['trial_id']}: unknown split {trial['split']!r}")
            elif not isinstance(trial.get("category"), str):
                raise DatasetError(f"trial {trial['trial_id']}: no category")
            entries[trial["trial_id"]] = entry
        dataset = cls(root, manifest, spec, allow_test, entries)
        if verify_files:
            for entry in entries.values():
                if entry["split"] != "test" or allow_test:
                    dataset._read(entry)
        return dataset

    @property
    def hash(self) -> str:
        return self.manifest["manifest_hash"]

    @property
    def version(self) -> int:
        return self.manifest["format_version"]

    @property
    def has_baseline(self) -> bool:
        """Whether the trials carry the baseline's joint rotations (version 2)."""
        return self.version >= 2

    def trials(self, split: str, category: str | None = None) -> list[dict]:
        """The trial entries of ``split`` (and ``category``), in manifest order."""
        if split not in SPLITS:
            raise DatasetError(f"split must be one of {SPLITS}, got {split!r}")
        return [
            t for t in self.entries.values()
            if t["split"] == split and (category is None or t["category"] == category)
        ]

    def pool(self, split: str) -> list[dict]:
        """What motion ``split`` holds: per garment preset and motion source (the trial's
        recorded ``source``, else its motion), the trials, frames, and how many trials are
        mirrored and time-warped (a warp other than 1); sorted by preset and source."""
        rows: dict[tuple[str, str], dict] = {}
        for trial in self.trials(split):
            key = trial_group(trial)
            row = rows.setdefault(
                key, {"preset": key[0], "source": key[1], "trials": 0, "frames": 0, "mirrored": 0, "warped": 0}
            )
            row["trials"] += 1
            row["frames"] += int(trial.get("frames", 0))
            row["mirrored"] += str(trial.get("mirrored", "false")).lower() == "true"
            row["warped"] += _warp(trial.get("time_warp")) != 1.0
        return [rows[key] for key in sorted(rows)]

    def holdouts(self) -> list[dict]:
        """Who and what each category holds (the train and validation splits, each test
        category), by source, from the manifest's entries (no trial file is read): its
        subjects as ranges, its CMU performers, the CMU takes it holds of performers that
        also train (a whole take held out), and its garment families; in ``SPLITS`` order."""

        def field(trial: dict, key: str) -> str:
            return str(trial.get(key) or trial.get("metadata", {}).get(key) or "")

        train_performers = {field(t, "performer") for t in self.trials("train")} - {""}
        rows = []
        for split in SPLITS:
            for category in self.categories(split):
                trials = self.trials(split, category)
                subjects = sorted({int(field(t, "subject")) for t in trials if field(t, "subject").isdigit()})
                takes = set()
                if split != "train":
                    takes = {field(t, "motion").removeprefix("bvh:") for t in trials
                             if field(t, "performer") in train_performers
                             and field(t, "motion").startswith("bvh:")}
                rows.append({
                    "category": category,
                    "subjects": _ranges(subjects),
                    "performers": sorted({field(t, "performer") for t in trials} - {""}),
                    "takes_of_training_performers": sorted(takes),
                    "garment_families": sorted({field(t, "garment_family") for t in trials} - {""}),
                })
        return rows

    def categories(self, split: str) -> list[str]:
        """The categories of ``split``'s trials, in order of first appearance."""
        return list(dict.fromkeys(t["category"] for t in self.trials(split)))

    def _read(self, trial: dict) -> bytes:
        entry = self.entries[trial["trial_id"]]
        if entry["split"] == "test" and not self.allow_test:
            raise TestSplitError(
                f"trial {entry['trial_id']} is a test trial; training and model selection "
                "never open test data (Dataset.open(..., allow_test=True) is for evaluation)"
            )
        data = (self.root / entry["file"]).read_bytes()
        if hashlib.sha256(data).hexdigest() != entry["sha256"]:
            raise DatasetError(f"{entry['file']}: content does not match the manifest")
        return data

    def load_trial(self, trial: dict) -> dict[str, np.ndarray]:
        """The trial's tensors, checked against its manifest hash and the spec's shapes;
        a version-1 trial gets ``present`` = ``valid`` and no ``baseline``."""
        tensors = load(self._read(trial))
        frames = trial["frames"]
        joints = len(self.spec.document["joints"])
        expected = {
            "features": (frames, len(self.spec.channels)),
            "displacement": (frames, len(self.spec.outputs("displacement"))),
            "joints": (frames, len(self.spec.outputs("joints"))),
            "valid": (frames,),
        }
        if self.has_baseline:
            expected.update(baseline=(frames, 4 * joints), present=(frames,))
        for name, shape in expected.items():
            if name not in tensors or tensors[name].shape != shape:
                got = tensors[name].shape if name in tensors else None
                raise DatasetError(f"{trial['file']}: {name} has shape {got}, expected {shape}")
        if not self.has_baseline:
            tensors["present"] = tensors["valid"].copy()
        return tensors


def _ranges(numbers: list[int]) -> str:
    """Sorted integers as runs: ``[1, 2, 3, 7]`` -> ``"1–3, 7"``."""
    runs: list[list[int]] = []
    for n in numbers:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return ", ".join(f"{a}–{b}" if a != b else f"{a}" for a, b in runs)


def trial_group(trial: dict) -> tuple[str, str]:
    """A trial's (garment preset, motion source): its recorded ``source``, else its motion.
    The groups the motion pool is counted in, and the ones ``--balance sources`` weighs
    equally."""
    metadata = trial.get("metadata") or {}
    return str(trial.get("preset", "?")), str(metadata.get("source") or trial.get("motion", "?"))


def _warp(value) -> float:
    """A trial's recorded time warp (a string in the manifest; absent or empty: none)."""
    try:
        return float(value) if value not in (None, "") else 1.0
    except (TypeError, ValueError):
        return 1.0


def window_indices(frames: int, window: int) -> np.ndarray:
    """[frames, window] frame indices, oldest first, repeating frame 0 at the start."""
    offsets = np.arange(window) - (window - 1)
    return np.maximum(np.arange(frames)[:, None] + offsets[None, :], 0)


@dataclass
class WindowedSplit:
    """One split's frames (selected channels), the windows that index them, and the runs
    a recurrent model goes through."""

    frames: np.ndarray  # [F, channels] float32, every frame of the split's trials
    targets: np.ndarray  # [F, outputs] float32
    windows: np.ndarray  # [samples, window] int64, indices into `frames`
    sample_frames: np.ndarray  # [samples] index of each sample's current frame
    sample_trials: np.ndarray  # [samples] index into `trial_ids`
    trial_ids: list[str]
    baseline: np.ndarray | None = None  # [F, joints * 4] float32 (version 2)
    frame_windows: np.ndarray | None = None  # [F, window] every frame's window
    usable: np.ndarray | None = None  # [F] bool: the window is all present
    valid: np.ndarray | None = None  # [F] bool: a target
    frame_trials: np.ndarray | None = None  # [F] index into `trial_ids` of each frame
    categories: list[str] = field(default_factory=list)  # per trial
    groups: list[tuple[str, str]] = field(default_factory=list)  # per trial: (preset, source)
    kind: str = ""  # the targets: displacement (hybrid) or joints (e2e)
    channels: list[str] = field(default_factory=list)  # the selected channels' names
    joint_names: list[str] = field(default_factory=list)  # the skeleton's joints, in order
    output_names: list[str] = field(default_factory=list)  # the targets' names, in order
    skeleton: str = ""

    def __len__(self) -> int:
        return len(self.windows)

    def inputs(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        windows = self.windows[rows]
        return self.frames[windows].reshape(len(windows), -1)

    def outputs(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        return self.targets[self.sample_frames[rows]]

    def baselines(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        if self.baseline is None:
            raise DatasetError("this dataset has no baseline tensor (format version 1): re-export it")
        return self.baseline[self.sample_frames[rows]]

    def frame_inputs(self, frames: np.ndarray) -> np.ndarray:
        """The flattened windows of arbitrary frames (any shape of indices)."""
        windows = self.frame_windows[frames]
        return self.frames[windows].reshape(*frames.shape, -1)

    def frame_weights(self) -> np.ndarray:
        """``[F]`` float32 weights under which every (preset, source) group of the split
        weighs the same in a mean over its samples, whatever its frames: a sample of a group
        of n samples weighs (samples / groups) / n, so each group's weights add up to
        samples / groups and their mean is 1 (1 everywhere when the groups are equal); a
        frame that is no sample weighs 0."""
        weights = np.zeros(len(self.frames), np.float32)
        if len(self) == 0:
            return weights
        names = sorted(set(self.groups))
        group_of_trial = np.array([names.index(g) for g in self.groups], np.int64)
        sample_groups = group_of_trial[self.sample_trials]
        counts = np.bincount(sample_groups, minlength=len(names))
        present = counts > 0
        share = len(self) / present.sum()
        per_group = np.where(present, share / np.maximum(counts, 1), 0.0)
        weights[self.sample_frames] = per_group[sample_groups]
        return weights

    def group_samples(self) -> dict[tuple[str, str], np.ndarray]:
        """The sample rows of each (preset, source) group, in sorted group order."""
        out = {}
        for group in sorted(set(self.groups)):
            trials = np.flatnonzero([g == group for g in self.groups])
            rows = np.flatnonzero(np.isin(self.sample_trials, trials))
            if len(rows):
                out[group] = rows
        return out

    def runs(self) -> list[tuple[int, int]]:
        """Maximal [start, end) stretches of usable frames within one trial."""
        usable, trial = self.usable, self.frame_trials
        if len(usable) == 0:
            return []
        # same[i]: frame i continues the run of frame i - 1 (one trial, both usable).
        same = np.concatenate([[False], (trial[1:] == trial[:-1]) & usable[:-1] & usable[1:]])
        starts = np.flatnonzero(usable & ~same)
        follows = np.concatenate([same[1:], [False]])
        ends = np.flatnonzero(usable & ~follows) + 1
        return list(zip(starts.tolist(), ends.tolist()))


def load_split(
    dataset: Dataset, split: str, spec: FeatureSpec, output: str, category: str | None = None
) -> WindowedSplit:
    """The windowed samples of ``split`` (optionally one category) for a (sub-)spec and
    ``output`` (hybrid | e2e)."""
    if output not in TARGET_TENSOR:
        raise DatasetError(f"output must be hybrid or e2e, got {output!r}")
    kind = TARGET_TENSOR[output]
    channels = spec.channel_indices_in(dataset.spec)
    targets = spec.output_indices_in(dataset.spec, kind)
    parts: dict[str, list] = {k: [] for k in ("frames", "labels", "baseline", "windows", "usable", "valid", "owner")}
    ids, categories, groups = [], [], []
    offset = 0
    for number, trial in enumerate(dataset.trials(split, category)):
        tensors = dataset.load_trial(trial)
        count = trial["frames"]
        index = window_indices(count, spec.window)
        usable = tensors["present"][index].all(axis=1).astype(bool)
        parts["frames"].append(tensors["features"][:, channels])
        parts["labels"].append(tensors[kind][:, targets])
        if dataset.has_baseline:
            parts["baseline"].append(tensors["baseline"])
        parts["windows"].append(index + offset)
        parts["usable"].append(usable)
        parts["valid"].append(tensors["valid"].astype(bool))
        parts["owner"].append(np.full(count, number))
        ids.append(trial["trial_id"])
        categories.append(trial["category"])
        groups.append(trial_group(trial))
        offset += count
    width, outputs = len(channels), len(targets)
    joints = len(spec.document["joints"])
    if not ids:
        return WindowedSplit(
            np.zeros((0, width), np.float32),
            np.zeros((0, outputs), np.float32),
            np.zeros((0, spec.window), np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            [],
            baseline=np.zeros((0, 4 * joints), np.float32) if dataset.has_baseline else None,
            frame_windows=np.zeros((0, spec.window), np.int64),
            usable=np.zeros(0, bool),
            valid=np.zeros(0, bool),
            frame_trials=np.zeros(0, np.int64),
            kind=kind,
            channels=list(spec.channels),
        joint_names=list(spec.document["joints"]),
        output_names=list(spec.outputs(kind)),
        skeleton=spec.skeleton,
        )
    frame_windows = np.concatenate(parts["windows"]).astype(np.int64)
    usable = np.concatenate(parts["usable"])
    valid = np.concatenate(parts["valid"])
    owner = np.concatenate(parts["owner"]).astype(np.int64)
    samples = np.flatnonzero(usable & valid)
    return WindowedSplit(
        np.concatenate(parts["frames"]).astype(np.float32),
        np.concatenate(parts["labels"]).astype(np.float32),
        frame_windows[samples],
        samples.astype(np.int64),
        owner[samples],
        ids,
        baseline=np.concatenate(parts["baseline"]).astype(np.float32) if dataset.has_baseline else None,
        frame_windows=frame_windows,
        usable=usable,
        valid=valid,
        categories=categories,
        groups=groups,
        frame_trials=owner,
        kind=kind,
        channels=list(spec.channels),
        joint_names=list(spec.document["joints"]),
        output_names=list(spec.outputs(kind)),
        skeleton=spec.skeleton,
    )


def channel_statistics(split: WindowedSplit, min_std: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std over the frames the split's samples use (present frames);
    a constant channel gets std 1 so that normalising leaves it at 0."""
    used = np.unique(split.windows)
    frames = split.frames[used].astype(np.float64)
    mean = frames.mean(axis=0)
    std = frames.std(axis=0)
    std = np.where(std < min_std, 1.0, std)
    return mean.astype(np.float32), std.astype(np.float32)
