"""Reads the dataset format that ``mocapd dataset`` writes (``mocap_infer::DatasetWriter``).

``DIR/manifest.json`` embeds the feature spec and lists the trials with their split;
``DIR/<trial_id>.safetensors`` holds f32 ``features`` [frames, channels_per_frame] (one
frame per row, not windowed), f32 ``displacement`` [frames, imus*3], f32 ``joints``
[frames, joints*3] and u8 ``valid`` [frames]. Windows are assembled here, at load time,
within each trial: frame t's window holds frames max(t - n + 1 + i, 0) for i in 0..n,
oldest first, so a trial's first frame is repeated until the window fills, exactly as
``mocap_infer::ContextWindow`` does at start-up. A sample is kept only when every frame in
its window is valid.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file

from .spec import FeatureSpec, canonical_json, sha256_hex

MANIFEST_FILE = "manifest.json"
FORMAT = "mocap-dataset"
FORMAT_VERSION = 1
SPLITS = ("train", "val", "test", "unseen")
TARGET_TENSOR = {"hybrid": "displacement", "e2e": "joints"}


class DatasetError(ValueError):
    """A dataset folder that does not match its manifest or the format."""


def manifest_hash(manifest: dict) -> str:
    """SHA-256 of the canonical JSON of the manifest without its ``manifest_hash`` key."""
    body = {k: v for k, v in manifest.items() if k != "manifest_hash"}
    return sha256_hex(canonical_json(body))


@dataclass
class Dataset:
    root: Path
    manifest: dict
    spec: FeatureSpec

    @classmethod
    def open(cls, root: str | Path, verify_files: bool = True) -> "Dataset":
        root = Path(root)
        path = root / MANIFEST_FILE
        try:
            manifest = json.loads(path.read_text())
        except FileNotFoundError as error:
            raise DatasetError(f"{path} does not exist") from error
        if manifest.get("format") != FORMAT or manifest.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{path}: format {manifest.get('format')!r} v{manifest.get('format_version')!r}, "
                f"expected {FORMAT!r} v{FORMAT_VERSION}"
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
        for trial in manifest["trials"]:
            if trial["split"] not in SPLITS:
                raise DatasetError(f"trial {trial['trial_id']}: unknown split {trial['split']!r}")
            if verify_files:
                digest = hashlib.sha256((root / trial["file"]).read_bytes()).hexdigest()
                if digest != trial["sha256"]:
                    raise DatasetError(f"{trial['file']}: content does not match the manifest")
        return cls(root, manifest, spec)

    @property
    def hash(self) -> str:
        return self.manifest["manifest_hash"]

    def trials(self, split: str) -> list[dict]:
        if split not in SPLITS:
            raise DatasetError(f"split must be one of {SPLITS}, got {split!r}")
        return [t for t in self.manifest["trials"] if t["split"] == split]

    def load_trial(self, trial: dict) -> dict[str, np.ndarray]:
        tensors = load_file(str(self.root / trial["file"]))
        frames = trial["frames"]
        expected = {
            "features": (frames, len(self.spec.channels)),
            "displacement": (frames, len(self.spec.outputs("displacement"))),
            "joints": (frames, len(self.spec.outputs("joints"))),
            "valid": (frames,),
        }
        for name, shape in expected.items():
            if name not in tensors or tensors[name].shape != shape:
                got = tensors[name].shape if name in tensors else None
                raise DatasetError(f"{trial['file']}: {name} has shape {got}, expected {shape}")
        return tensors


def window_indices(frames: int, window: int) -> np.ndarray:
    """[frames, window] frame indices, oldest first, repeating frame 0 at the start."""
    offsets = np.arange(window) - (window - 1)
    return np.maximum(np.arange(frames)[:, None] + offsets[None, :], 0)


@dataclass
class WindowedSplit:
    """One split's frames (selected channels) and the windows that index them."""

    frames: np.ndarray  # [all frames of the split's trials, channels] float32
    targets: np.ndarray  # [all frames, outputs] float32
    windows: np.ndarray  # [samples, window] int64, indices into `frames`
    sample_frames: np.ndarray  # [samples] index of each sample's current frame
    sample_trials: np.ndarray  # [samples] index into `trial_ids`
    trial_ids: list[str]

    def __len__(self) -> int:
        return len(self.windows)

    def inputs(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        windows = self.windows[rows]
        return self.frames[windows].reshape(len(windows), -1)

    def outputs(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        return self.targets[self.sample_frames[rows]]


def load_split(dataset: Dataset, split: str, spec: FeatureSpec, output: str) -> WindowedSplit:
    """The windowed samples of ``split`` for a (sub-)spec and ``output`` (hybrid | e2e)."""
    if output not in TARGET_TENSOR:
        raise DatasetError(f"output must be hybrid or e2e, got {output!r}")
    kind = TARGET_TENSOR[output]
    channels = spec.channel_indices_in(dataset.spec)
    targets = spec.output_indices_in(dataset.spec, kind)
    frames, labels, windows, current, owners, ids = [], [], [], [], [], []
    offset = 0
    for number, trial in enumerate(dataset.trials(split)):
        tensors = dataset.load_trial(trial)
        count = trial["frames"]
        index = window_indices(count, spec.window)
        keep = tensors["valid"][index].all(axis=1).astype(bool)
        frames.append(tensors["features"][:, channels])
        labels.append(tensors[kind][:, targets])
        windows.append(index[keep] + offset)
        current.append(np.arange(count)[keep] + offset)
        owners.append(np.full(int(keep.sum()), number))
        ids.append(trial["trial_id"])
        offset += count
    width, outputs = len(channels), len(targets)
    if not frames:
        return WindowedSplit(
            np.zeros((0, width), np.float32),
            np.zeros((0, outputs), np.float32),
            np.zeros((0, spec.window), np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            [],
        )
    return WindowedSplit(
        np.concatenate(frames).astype(np.float32),
        np.concatenate(labels).astype(np.float32),
        np.concatenate(windows).astype(np.int64),
        np.concatenate(current).astype(np.int64),
        np.concatenate(owners).astype(np.int64),
        ids,
    )


def channel_statistics(split: WindowedSplit, min_std: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std over the frames the split's samples use (valid frames);
    a constant channel gets std 1 so that normalising leaves it at 0."""
    used = np.unique(split.windows)
    frames = split.frames[used].astype(np.float64)
    mean = frames.mean(axis=0)
    std = frames.std(axis=0)
    std = np.where(std < min_std, 1.0, std)
    return mean.astype(np.float32), std.astype(np.float32)
