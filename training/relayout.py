"""Re-exports a local network in the current graph layout, its weights and metadata kept.

    python -m training.relayout MODEL.onnx [OUT.onnx]     # OUT default: MODEL, in place

The layout of the exported graph changed after the shipped local networks were trained
(``training.model.Network._local``: the baseline is gathered with the window, so a unit's
inputs meet the first layer as one product, where tract split the old concatenation of
two gathers into two); the arithmetic is the same, so a network need not be retrained to
get it. The weights, standardisation, unit codes and gather indices are read
from the file, the network rebuilt and exported again, and every metadata entry (gate
floors included) is copied over in order. The new file is refused unless onnxruntime
answers it as it answers the old one, within ``TOLERANCE``, on 64 windows drawn around the
training statistics with random unit baseline rotations (the shipped files: to the bit).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import torch
from onnx import numpy_helper

from . import export
from .model import LocalLayout, Network, NetworkShape
from .spec import FeatureSpec

# onnxruntime on the two layouts: the products sum in another order, nothing else changes.
TOLERANCE = 1e-5


def _values(proto: onnx.ModelProto) -> dict[str, np.ndarray]:
    """Every constant of the graph by name: initializers and Constant nodes."""
    values = {t.name: numpy_helper.to_array(t).copy() for t in proto.graph.initializer}
    for node in proto.graph.node:
        if node.op_type == "Constant":
            values[node.output[0]] = numpy_helper.to_array(node.attribute[0].t).copy()
    return values


def rebuild(proto: onnx.ModelProto) -> tuple[Network, str]:
    """The local network of ``proto`` as a module, and its ``export`` output (e2e or hybrid)."""
    metadata = {entry.key: entry.value for entry in proto.metadata_props}
    architecture = metadata.get(export.KEY_ARCHITECTURE, "")
    if not architecture.startswith("local "):
        raise ValueError(f"not a local network (architecture {architecture!r})")
    layers, width = (int(n) for n in architecture.split()[1].split("x"))
    values = _values(proto)
    if "network.local_shift" in values:
        raise ValueError("already in the current layout")
    inputs = {i.name: i.type.tensor_type.shape.dim[1].dim_value for i in proto.graph.input}
    producer = {out: node for node in proto.graph.node for out in node.output}
    # The window's gather reads the standardised features; the baseline's, its reshape.
    gathers = [n for n in proto.graph.node if n.op_type == "Gather"]

    def origin(name: str) -> str:  # the graph input a value derives from, by first inputs
        while name in producer and producer[name].input:
            name = producer[name].input[0]
        return name

    window = [g for g in gathers if origin(g.input[0]) == export.INPUT_NAME]
    quaternions = [g for g in gathers if origin(g.input[0]) == export.BASELINE_NAME]
    needed = ("network.unit_code", "network.mean", "network.std", "network.head.weight")
    baseline_input = export.BASELINE_NAME in inputs
    if (
        len(window) != 1
        or len(quaternions) != int(baseline_input)
        or not all(name in values for name in needed)
    ):
        raise ValueError("not laid out as the exporter wrote local networks")
    units = values["network.unit_code"].shape[0]
    indices = values[window[0].input[1]].reshape(units, -1)
    joints_read = values[quaternions[0].input[1]] if quaternions else np.zeros(units, np.int64)
    kind = metadata[export.KEY_OUTPUT_KIND]
    gated = "network.gate.weight" in values
    form = "gated" if gated else ("residual" if kind == export.RESIDUAL_KIND else "absolute")
    output = "hybrid" if kind == export.OUTPUT_KIND["hybrid"] else "e2e"
    joints = len(FeatureSpec.from_json(metadata[export.KEY_SPEC_JSON]).document["joints"])
    shape = NetworkShape(
        architecture="local",
        inputs=inputs[export.INPUT_NAME],
        outputs=values["network.head.weight"].shape[0] * units,
        joints=joints,
        layers=layers,
        width=width,
        form=form,
        baseline_input=baseline_input,
        local_inputs=indices.shape[1],
        local_units=units,
    )
    layout = LocalLayout(indices=indices.astype(np.int64), baseline_joints=joints_read.astype(np.int64))
    network = Network(shape, values["network.mean"], values["network.std"], local=layout)
    state = network.state_dict()
    weights = [name for name in state if name.split(".")[0] in ("trunk", "head", "gate")]
    missing = [name for name in weights if f"network.{name}" not in values]
    if missing:
        raise ValueError(f"the file lacks the weights {missing}")
    state.update({name: torch.as_tensor(values[f"network.{name}"]) for name in weights})
    network.load_state_dict(state)
    return network, output


def _answers(proto: onnx.ModelProto, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
    session = onnxruntime.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    return session.run(None, feeds)


def relayout(source: Path, target: Path) -> float:
    """Writes ``source``'s network to ``target`` in the current layout; the largest
    difference of onnxruntime's answers between the two files."""
    old = onnx.load(str(source))
    network, output = rebuild(old)
    new = export.onnx_graph(network, output)
    shape = network.shape
    rng = np.random.default_rng(0)
    mean, std = network.mean.numpy(), network.std.numpy()
    feeds = {export.INPUT_NAME: (mean + std * rng.standard_normal((64, shape.inputs))).astype(np.float32)}
    if shape.baseline_input:
        q = rng.standard_normal((64, shape.joints, 4))
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        q[..., 0] = np.abs(q[..., 0])
        feeds[export.BASELINE_NAME] = q.reshape(64, -1).astype(np.float32)
    before, after = _answers(old, feeds), _answers(new, feeds)
    difference = max(float(np.max(np.abs(a - b))) for a, b in zip(before, after))
    if len(before) != len(after) or not difference <= TOLERANCE:
        raise ValueError(f"the re-laid-out graph answers differently (by {difference:.3g})")
    metadata = {entry.key: entry.value for entry in old.metadata_props}
    export.write_onnx(new, metadata, target)
    return difference


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.relayout", description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path)
    parser.add_argument("out", type=Path, nargs="?")
    args = parser.parse_args(argv)
    try:
        difference = relayout(args.model, args.out or args.model)
    except (OSError, ValueError, KeyError, onnx.onnx_cpp2py_export.checker.ValidationError) as error:
        print(f"relayout: {args.model}: {error}", file=sys.stderr)
        return 1
    print(f"{args.out or args.model}: re-laid out, onnxruntime's answers within {difference:.2g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
