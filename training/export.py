"""ONNX export with the normalisation in the graph and the metadata ``mocap-infer`` checks.

The keys and graph names mirror ``mocap_infer::keys`` and ``mocap_infer::names``;
``OnnxModel::load`` refuses a model whose spec hash, window, skeleton or output kind
differs from the running configuration. The committed parity fixtures
(``crates/infer/tests/fixtures``) are exported through this module, so a key renamed on
one side fails the Rust tests.

The graph, batch axis dynamic:

- inputs ``features`` [batch, window × channels]; ``baseline`` [batch, joints × 4] when
  the network reads the baseline; ``state`` [batch, layers × width] for a GRU;
- outputs, in this order: ``displacement`` | ``joints`` | ``residual`` (3 per IMU or
  joint); ``gate`` [batch, joints] (gated form); ``state_next`` (GRU). A GRU is exported
  as its single step: the estimator feeds ``state_next`` back as the next ``state``.
"""

from __future__ import annotations

import json
from pathlib import Path

import onnx
import torch

from .model import Network, Normalised
from .spec import FeatureSpec

EULER_CONVENTION = "intrinsic_zyx_rad"
OUTPUT_KIND = {"hybrid": "displacement", "e2e": "joints"}
RESIDUAL_KIND = "joint_residual"
INPUT_NAME = "features"
BASELINE_NAME = "baseline"
STATE_NAME = "state"
GATE_NAME = "gate"
STATE_NEXT_NAME = "state_next"
RESIDUAL_NAME = "residual"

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
KEY_GATE = "mocap.io.gate"
KEY_BASELINE_INPUT = "mocap.io.baseline_input"
KEY_STATE_LEN = "mocap.io.state_len"
KEY_ARCHITECTURE = "mocap.architecture"


def output_kind(output: str, form: str = "absolute") -> str:
    """The ``mocap.output_kind`` of a network: ``displacement``, ``joints`` or
    ``joint_residual``."""
    if output not in OUTPUT_KIND:
        raise ValueError(f"output must be hybrid or e2e, got {output!r}")
    if form != "absolute":
        if output != "e2e":
            raise ValueError(f"form {form} is for end-to-end networks")
        return RESIDUAL_KIND
    return OUTPUT_KIND[output]


def model_metadata(
    spec: FeatureSpec, output: str, manifest_hash: str, validation: dict, command: str, model=None
) -> dict[str, str]:
    shape = model.shape if isinstance(model, Network) else None
    metadata = {
        KEY_SPEC_VERSION: str(spec.document["version"]),
        KEY_SPEC_HASH: spec.hash,
        KEY_SPEC_JSON: spec.json,
        KEY_SKELETON: spec.skeleton,
        KEY_WINDOW: str(spec.window),
        KEY_OUTPUT_KIND: output_kind(output, shape.form if shape else "absolute"),
        KEY_EULER: EULER_CONVENTION,
        KEY_MANIFEST_HASH: manifest_hash,
        KEY_COMMAND: command,
        KEY_VALIDATION: json.dumps(validation, sort_keys=True),
    }
    if shape is not None:
        metadata[KEY_ARCHITECTURE] = shape.describe()
        if shape.gated:
            metadata[KEY_GATE] = "joint_logit"
        if shape.baseline_input:
            metadata[KEY_BASELINE_INPUT] = "q_parent_child_wxyz"
        if shape.state_len:
            metadata[KEY_STATE_LEN] = str(shape.state_len)
    return metadata


def _pack(*outputs):
    """The graph's outputs without the absent ones; one tensor when there is one."""
    present = tuple(o for o in outputs if o is not None)
    return present[0] if len(present) == 1 else present


class _Features(torch.nn.Module):
    def __init__(self, network):
        super().__init__()
        self.network = network

    def forward(self, features):
        result = self.network(features)
        return _pack(*result) if isinstance(result, tuple) else result


class _FeaturesBaseline(_Features):
    def forward(self, features, baseline):
        return _pack(*self.network(features, baseline))


class _FeaturesState(_Features):
    def forward(self, features, state):
        return _pack(*self.network.step(features, None, state))


class _FeaturesBaselineState(_Features):
    def forward(self, features, baseline, state):
        return _pack(*self.network.step(features, baseline, state))


def graph_io(model, output: str) -> tuple[torch.nn.Module, list[str], list[str], list[int]]:
    """The module to export, its input and output names, and each input's width."""
    if not isinstance(model, Network):  # a fixture of known weights (training.model.Normalised)
        return _Features(model), [INPUT_NAME], [OUTPUT_KIND[output]], [model.mean.numel()]
    shape = model.shape
    inputs, widths = [INPUT_NAME], [shape.inputs]
    if shape.baseline_input:
        inputs.append(BASELINE_NAME)
        widths.append(shape.baseline_len)
    if shape.state_len:
        inputs.append(STATE_NAME)
        widths.append(shape.state_len)
    outputs = [RESIDUAL_NAME if shape.residual else OUTPUT_KIND[output]]
    if shape.gated:
        outputs.append(GATE_NAME)
    if shape.state_len:
        outputs.append(STATE_NEXT_NAME)
    wrapper = {
        (False, False): _Features,
        (True, False): _FeaturesBaseline,
        (False, True): _FeaturesState,
        (True, True): _FeaturesBaselineState,
    }[(shape.baseline_input, bool(shape.state_len))]
    return wrapper(model), inputs, outputs, widths


def export_onnx(
    model: Network | Normalised,
    spec: FeatureSpec,
    output: str,
    path: str | Path,
    *,
    manifest_hash: str,
    validation: dict,
    command: str,
    extra_metadata: dict[str, str] | None = None,
) -> dict[str, str]:
    """Writes ``model`` to ``path`` as one self-contained ONNX file laid out as the module
    says; returns the metadata written (``extra_metadata`` is added as is, for fixtures)."""
    metadata = model_metadata(spec, output, manifest_hash, validation, command, model)
    metadata.update(extra_metadata or {})
    write_onnx(onnx_graph(model, output), metadata, path)
    return metadata


def onnx_graph(model: Network | Normalised, output: str) -> onnx.ModelProto:
    """``model``'s graph as the exporter writes it, without metadata."""
    model = model.eval()
    wrapper, inputs, outputs, widths = graph_io(model, output)
    wrapper.eval()
    examples = tuple(torch.zeros(2, width) for width in widths)
    batch = torch.export.Dim("batch", min=1)
    program = torch.onnx.export(
        wrapper,
        examples,
        input_names=inputs,
        output_names=outputs,
        dynamic_shapes=tuple({0: batch} for _ in examples),
        dynamo=True,
        external_data=False,
        verbose=False,
    )
    return program.model_proto


def write_onnx(proto: onnx.ModelProto, metadata: dict[str, str], path: str | Path) -> None:
    """Writes ``proto`` to ``path`` carrying ``metadata`` (in its order) and nothing else."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    del proto.metadata_props[:]
    for key, value in metadata.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(proto)
    onnx.save_model(proto, str(path))


def read_metadata(path: str | Path) -> dict[str, str]:
    proto = onnx.load(str(path), load_external_data=False)
    return {entry.key: entry.value for entry in proto.metadata_props}
