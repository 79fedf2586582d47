import json

import numpy as np
import onnx
import onnxruntime
import pytest
import torch

from training import export, model, relayout
from training.spec import SPEC_VERSION

from .conftest import REPO

UNITS, OWN, INPUTS = 3, 6, 30


class GatheredApart(model.Network):
    """The layout the shipped local networks were exported in before the relayout (the
    window and the baseline gathered apart, then concatenated), written out again here as
    the reference the relayout must read."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        del self.local_shift, self.local_scale

    def _local(self, features, baseline):
        units, own = self.local.shape[0], self.shape.local_inputs
        x = (features - self.mean) / self.std
        parts = [torch.index_select(x, 1, self.local[:, :own].flatten()).reshape(-1, units, own)]
        if self.shape.baseline_input:
            joints = (self.local[:, own] - self.shape.inputs) // 4
            parts.append(torch.index_select(baseline.reshape(-1, self.shape.joints, 4), 1, joints))
        parts.append(self.unit_code.expand(x.shape[0], -1, -1))
        rows = torch.cat(parts, dim=-1).reshape(-1, self.trunk[0].in_features)
        main, gate = self._heads(self.trunk(rows))
        return main.reshape(-1, units * main.shape[-1]), (None if gate is None else gate.reshape(-1, units))


def network(cls, form: str, baseline_input: bool):
    rng = np.random.default_rng(7)
    shape = model.NetworkShape(
        architecture="local", inputs=INPUTS, outputs=3 * UNITS, joints=UNITS, layers=2, width=16,
        form=form, baseline_input=baseline_input, local_inputs=OWN, local_units=UNITS,
    )
    layout = model.LocalLayout(
        indices=rng.permutation(INPUTS)[: UNITS * OWN].reshape(UNITS, OWN).astype(np.int64),
        baseline_joints=np.asarray([2, 0, 1], np.int64),
    )
    mean, std = rng.normal(size=INPUTS), rng.uniform(0.5, 2.0, size=INPUTS)
    torch.manual_seed(3)
    net = cls(shape, mean, std, local=layout)
    with torch.no_grad():  # the heads start at zero: weights that show every input
        for parameter in net.parameters():
            parameter.normal_(0.0, 0.5)
    return net.eval()


def feeds(net) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(11)
    inputs = {"features": rng.normal(size=(5, INPUTS)).astype(np.float32)}
    if net.shape.baseline_input:
        inputs["baseline"] = rng.normal(size=(5, 4 * UNITS)).astype(np.float32)
    return inputs


SPEC = {  # what the relayout reads of a spec: its joints
    "version": SPEC_VERSION, "channels": [f"c{i}" for i in range(INPUTS)], "segments": [],
    "joints": ["j0", "j1", "j2"], "outputs": {}, "window": 1, "skeleton": "test", "orientation": "none",
}
METADATA = {
    export.KEY_SPEC_JSON: json.dumps(SPEC),
    export.KEY_ARCHITECTURE: "local 2x16",
    "mocap.io.gate_floor": "0.25,0,1",
    "mocap.training.command": "python -m training.train --x",
}


@pytest.mark.parametrize("form, baseline_input", [("gated", True), ("absolute", True), ("residual", False)])
def test_a_network_gathered_apart_is_re_laid_out_to_the_same_answers_and_metadata(tmp_path, form, baseline_input):
    old = network(GatheredApart, form, baseline_input)
    kind = export.RESIDUAL_KIND if form != "absolute" else "joints"
    metadata = {**METADATA, export.KEY_OUTPUT_KIND: kind}
    if baseline_input:
        metadata[export.KEY_BASELINE_INPUT] = "q_parent_child_wxyz"
    source, target = tmp_path / "old.onnx", tmp_path / "new.onnx"
    export.write_onnx(export.onnx_graph(old, "e2e"), metadata, source)
    assert "network.mean" in relayout._values(onnx.load(str(source)))

    assert relayout.relayout(source, target) <= relayout.TOLERANCE
    assert export.read_metadata(target) == metadata
    assert list(export.read_metadata(target)) == list(metadata)
    proto = onnx.load(str(target))
    assert [n.op_type for n in proto.graph.node].count("Gather") == 1
    # Against the PyTorch module of the old layout, independently of either file.
    inputs = feeds(old)
    with torch.no_grad():
        expected = export.graph_io(old, "e2e")[0](*(torch.from_numpy(v) for v in inputs.values()))
    expected = [e.numpy() for e in (expected if isinstance(expected, tuple) else (expected,))]
    session = onnxruntime.InferenceSession(str(target), providers=["CPUExecutionProvider"])
    found = session.run(None, inputs)
    assert len(found) == len(expected) == (2 if form == "gated" else 1)
    for f, e in zip(found, expected):
        np.testing.assert_allclose(f, e, rtol=1e-5, atol=1e-5)

    with pytest.raises(ValueError, match="already in the current layout"):
        relayout.relayout(target, tmp_path / "again.onnx")


def test_a_file_that_is_not_a_local_network_is_a_one_line_error(tmp_path, capsys):
    paper = REPO / "crates" / "infer" / "tests" / "fixtures" / "paper_e2e.onnx"
    assert relayout.main([str(paper), str(tmp_path / "out.onnx")]) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "not a local network" in error
    assert not (tmp_path / "out.onnx").exists()
    assert relayout.main([str(tmp_path / "missing.onnx")]) == 1
    assert "missing.onnx" in capsys.readouterr().err
