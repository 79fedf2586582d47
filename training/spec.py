"""The feature spec as Rust writes it: canonical JSON, its hash, narrowing by name.

``mocap_infer::FeatureSpec`` is the single definition of the layout. This module reads
that JSON and never rebuilds a channel list from parameters; :func:`select` narrows a
spec by filtering channel *names* and reproduces the bytes (and so the hash) that
``FeatureSpec::select`` gives in Rust for the same parameters, which
``tests/test_spec.py`` checks against files Rust generated.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

SPEC_VERSION = 1
ORIENTATIONS = ("none", "relative_to_root")
OUTPUT_KINDS = ("displacement", "joints")


class SpecError(ValueError):
    """A spec that is malformed or cannot be narrowed as asked."""


def canonical_json(value: Any) -> str:
    """Sorted keys, no whitespace: the bytes the Rust side hashes."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def sha256_hex(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class FeatureSpec:
    """A parsed spec; ``document`` is the JSON object exactly as Rust wrote it."""

    document: dict

    @classmethod
    def from_json(cls, text: str) -> "FeatureSpec":
        return cls.from_document(json.loads(text))

    @classmethod
    def from_document(cls, document: dict) -> "FeatureSpec":
        if document.get("version") != SPEC_VERSION:
            raise SpecError(
                f"feature spec version {document.get('version')!r} is not supported "
                f"(this package reads version {SPEC_VERSION})"
            )
        for key in ("channels", "segments", "joints", "outputs", "window", "skeleton"):
            if key not in document:
                raise SpecError(f"feature spec lacks {key!r}")
        if document["orientation"] not in ORIENTATIONS:
            raise SpecError(f"unknown orientation feature {document['orientation']!r}")
        return cls(document)

    @property
    def json(self) -> str:
        return canonical_json(self.document)

    @property
    def hash(self) -> str:
        return sha256_hex(self.json)

    @property
    def channels(self) -> list[str]:
        return self.document["channels"]

    @property
    def window(self) -> int:
        return self.document["window"]

    @property
    def skeleton(self) -> str:
        return self.document["skeleton"]

    @property
    def imus_per_segment(self) -> int:
        return self.document["imus_per_segment"]

    @property
    def ir(self) -> bool:
        return self.document["ir"]

    @property
    def orientation(self) -> str:
        return self.document["orientation"]

    @property
    def input_len(self) -> int:
        return self.window * len(self.channels)

    def outputs(self, kind: str) -> list[str]:
        if kind not in OUTPUT_KINDS:
            raise SpecError(f"output kind must be one of {OUTPUT_KINDS}, got {kind!r}")
        return self.document["outputs"][kind]

    def channel_indices_in(self, parent: "FeatureSpec") -> list[int]:
        return _indices(self.channels, parent.channels, "channel")

    def output_indices_in(self, parent: "FeatureSpec", kind: str) -> list[int]:
        return _indices(self.outputs(kind), parent.outputs(kind), f"{kind} output")


def _indices(names: list[str], parent: list[str], what: str) -> list[int]:
    position = {name: i for i, name in enumerate(parent)}
    missing = [n for n in names if n not in position]
    if missing:
        raise SpecError(f"{what} {missing[0]!r} is not in the parent spec")
    return [position[n] for n in names]


def select(
    parent: FeatureSpec,
    *,
    imus_per_segment: int | None = None,
    ir: bool | None = None,
    orientation: str | None = None,
    window: int | None = None,
) -> FeatureSpec:
    """Narrows ``parent`` by channel name; ``None`` keeps the parent's setting."""
    doc = parent.document
    imus = doc["imus_per_segment"] if imus_per_segment is None else imus_per_segment
    use_ir = doc["ir"] if ir is None else ir
    orient = doc["orientation"] if orientation is None else orientation
    frames = doc["window"] if window is None else window
    if not 1 <= imus <= doc["imus_per_segment"]:
        raise SpecError(f"cannot select {imus} IMUs per segment from {doc['imus_per_segment']}")
    if use_ir and not doc["ir"]:
        raise SpecError("cannot select IR from a spec without IR")
    if orient not in ORIENTATIONS or (orient != "none" and orient != doc["orientation"]):
        raise SpecError(f"cannot select orientation {orient!r} from {doc['orientation']!r}")
    if frames < 1:
        raise SpecError(f"the context window must hold at least one frame, got {frames}")

    dropped_imus = {f".imu{k}." for k in range(imus, doc["imus_per_segment"])}

    def keep(name: str) -> bool:
        if any(tag in name for tag in dropped_imus):
            return False
        if not use_ir and name.endswith(".ir"):
            return False
        if orient == "none" and ".orient." in name:
            return False
        return True

    narrowed = dict(doc)
    narrowed.update(
        imus_per_segment=imus,
        ir=use_ir,
        orientation=orient,
        window=frames,
        channels=[n for n in doc["channels"] if keep(n)],
        outputs={
            "displacement": [n for n in doc["outputs"]["displacement"] if keep(n)],
            "joints": list(doc["outputs"]["joints"]),
        },
    )
    return FeatureSpec.from_document(narrowed)
