"""ONNX export with the normalisation in the graph and the metadata ``mocap-infer`` checks.

The keys mirror ``mocap_infer::keys``; ``OnnxModel::load`` refuses a model whose spec
hash, window, skeleton or output kind differs from the running configuration. The
committed parity fixture (``crates/infer/tests/fixtures``) is exported through this
module, so a key renamed on one side fails the Rust tests.
"""

from __future__ import annotations

import json
from pathlib import Path

import onnx
import torch

from .spec import FeatureSpec

EULER_CONVENTION = "intrinsic_zyx_rad"
OUTPUT_KIND = {"hybrid": "displacement", "e2e": "joints"}
INPUT_NAME = "features"

KEY_SPEC_VERSION = "mocap.feature_spec.version"
KEY_SPEC_HASH = "mocap.feature_spec.hash"
KEY_SPEC_JSON = "mocap.feature_spec.json"
KEY_SKELETON = "mocap.skeleton"
KEY_WINDOW = "mocap.window"
KEY_OUTPUT_KIND = "mocap.output_kind"
KEY_EULER = "mocap.euler_convention"
KEY_MANIFEST_HASH = "mocap.training.manifest_hash"
KEY_COMMAND = "mocap.training.command"
KEY_VALIDATION = "mocap.validation.metrics"


def model_metadata(
    spec: FeatureSpec, output: str, manifest_hash: str, validation: dict, command: str
) -> dict[str, str]:
    if output not in OUTPUT_KIND:
        raise ValueError(f"output must be hybrid or e2e, got {output!r}")
    return {
        KEY_SPEC_VERSION: str(spec.document["version"]),
        KEY_SPEC_HASH: spec.hash,
        KEY_SPEC_JSON: spec.json,
        KEY_SKELETON: spec.skeleton,
        KEY_WINDOW: str(spec.window),
        KEY_OUTPUT_KIND: OUTPUT_KIND[output],
        KEY_EULER: EULER_CONVENTION,
        KEY_MANIFEST_HASH: manifest_hash,
        KEY_COMMAND: command,
        KEY_VALIDATION: json.dumps(validation, sort_keys=True),
    }


def export_onnx(
    model: torch.nn.Module,
    spec: FeatureSpec,
    output: str,
    path: str | Path,
    *,
    manifest_hash: str,
    validation: dict,
    command: str,
) -> dict[str, str]:
    """Writes ``model`` (a :class:`training.model.Normalised`) to ``path`` as one
    self-contained ONNX file with input ``features`` [batch, window × channels] and
    output ``displacement`` or ``joints``; returns the metadata written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = model_metadata(spec, output, manifest_hash, validation, command)
    model = model.eval()
    example = torch.zeros(2, spec.input_len)
    batch = torch.export.Dim("batch", min=1)
    program = torch.onnx.export(
        model,
        (example,),
        input_names=[INPUT_NAME],
        output_names=[OUTPUT_KIND[output]],
        dynamic_shapes=({0: batch},),
        dynamo=True,
        external_data=False,
        verbose=False,
    )
    proto = program.model_proto
    del proto.metadata_props[:]
    for key, value in metadata.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(proto)
    onnx.save_model(proto, str(path))
    return metadata


def read_metadata(path: str | Path) -> dict[str, str]:
    proto = onnx.load(str(path), load_external_data=False)
    return {entry.key: entry.value for entry in proto.metadata_props}
