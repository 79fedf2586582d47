import hashlib
import json

import pytest

from training.spec import FeatureSpec, SpecError, select

from .conftest import REPO


def test_the_committed_rust_spec_is_read_as_is(default_spec):
    raw = (REPO / "models" / "feature_spec.json").read_bytes()
    assert default_spec.json.encode() == raw
    assert default_spec.hash == hashlib.sha256(raw).hexdigest()
    assert default_spec.input_len == 1001
    assert default_spec.channels[10] == "head.ir"
    assert len(default_spec.outputs("displacement")) == 39
    assert len(default_spec.outputs("joints")) == 36


def test_selection_by_name_reproduces_rust_bytes_and_hashes(full_spec, selections):
    assert len(selections["selections"]) == 16
    for case in selections["selections"]:
        narrowed = select(
            full_spec,
            imus_per_segment=case["imus_per_segment"],
            ir=case["ir"],
            orientation=case["orientation"],
            window=case["window"],
        )
        assert narrowed.json == case["json"], case
        assert narrowed.hash == case["hash"]
        # Channels are found in the parent by name, in the parent's order.
        indices = narrowed.channel_indices_in(full_spec)
        assert indices == sorted(indices)
        assert [full_spec.channels[i] for i in indices] == narrowed.channels


def test_selecting_more_than_the_parent_has_is_refused(default_spec, full_spec):
    with pytest.raises(SpecError, match="2 IMUs"):
        select(default_spec, imus_per_segment=2)
    with pytest.raises(SpecError, match="orientation"):
        select(default_spec, orientation="relative_to_root")
    with pytest.raises(SpecError, match="window"):
        select(full_spec, window=0)
    with pytest.raises(SpecError, match="IR"):
        select(select(full_spec, ir=False), ir=True)


def test_an_unknown_version_is_refused(default_spec):
    document = json.loads(default_spec.json)
    document["version"] = 2
    with pytest.raises(SpecError, match="version 2"):
        FeatureSpec.from_document(document)
