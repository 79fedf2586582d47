"""The end-to-end forms beyond the paper: residual and gated corrections of the baseline,
and the recurrent (GRU) architecture."""

import numpy as np
import pytest
import torch

from training import fit as fitting
from training.dataset import Dataset, load_split
from training.fit import FitConfig, build_network, evaluate, final_answer, fit, lanes_of, predict
from training.model import angle_metrics, baseline_euler, compose, exp_map, per_sample_loss, quat_mul
from training.spec import select
from training.synthetic import make_learnable_dataset

QUICK = dict(layers=2, width=32, batch_size=64, learning_rate=3e-3, progress=False)


@pytest.fixture(scope="module")
def corrected(tmp_path_factory, full_spec):
    """A dataset whose baseline is the truth turned by a learnable error (up to 0.3 rad per
    axis, a function of the current features); absent frames make several runs a trial."""
    root = tmp_path_factory.mktemp("corrected")
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none")
    make_learnable_dataset(root, spec, trials_per_split={"train": 16, "validation": 3}, frames=200,
                           invalid_every=70, seed=5)
    return Dataset.open(root)


def splits(dataset, window):
    spec = select(dataset.spec, window=window)
    return [load_split(dataset, name, spec, "e2e") for name in ("train", "validation")]


def baseline_mae_deg(split):
    return angle_metrics(baseline_euler(split.baselines()), split.outputs())["mae_deg"]


def baseline_rmse_deg(split):
    return angle_metrics(baseline_euler(split.baselines()), split.outputs())["rmse_deg"]


def test_the_rotation_algebra_composes_on_the_right_and_exp_is_exact_at_zero():
    zero = torch.zeros(3, dtype=torch.float64)
    assert exp_map(zero).tolist() == [1.0, 0.0, 0.0, 0.0]
    # exp(a z) · exp(b z) = exp((a + b) z), and compose(q, r) = q · exp(r).
    a, b = torch.tensor([0, 0, 0.3], dtype=torch.float64), torch.tensor([0, 0, -0.5], dtype=torch.float64)
    torch.testing.assert_close(quat_mul(exp_map(a), exp_map(b)), exp_map(a + b))
    q = exp_map(torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64))
    r = torch.tensor([0.4, 0.0, -0.1], dtype=torch.float64)
    torch.testing.assert_close(compose(q, r)[0], quat_mul(q, exp_map(r)))
    # A gate logit of -inf is the baseline, +inf the full correction.
    big = torch.tensor([60.0], dtype=torch.float64)
    torch.testing.assert_close(compose(q, r, -big)[0], q)
    torch.testing.assert_close(compose(q, r, big)[0], quat_mul(q, exp_map(r)))
    # Finite gradients at a zero correction (where a residual network starts).
    r0 = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    compose(q, r0).sum().backward()
    assert torch.isfinite(r0.grad).all() and r0.grad.abs().sum() > 0


@pytest.mark.parametrize("architecture, form, baseline_input, gate_bias", [
    ("mlp", "residual", False, 0.0),
    ("mlp", "gated", True, -2.0),
    ("gru", "residual", False, 0.0),
    ("gru", "gated", True, 3.0),
    ("local", "residual", False, 0.0),
    ("local", "gated", True, -1.0),
])
def test_an_untrained_residual_network_is_the_baseline(corrected, architecture, form, baseline_input, gate_bias):
    """Never worse by construction: before training, the answer is the baseline's."""
    train, val = splits(corrected, window=2)
    config = FitConfig(layers=2, width=8, architecture=architecture, form=form,
                       baseline_input=baseline_input, gate_bias=gate_bias)
    model = build_network(train, config)
    main, gate = predict(model, val)
    assert np.all(main == 0)
    assert (gate is None) == (form == "residual")
    answer = final_answer(model, val)
    np.testing.assert_allclose(answer, baseline_euler(val.baselines()), rtol=0, atol=1e-6)
    assert evaluate(model, val)["mae_deg"] == pytest.approx(baseline_mae_deg(val), abs=1e-4)


@pytest.mark.parametrize("form", ["residual", "gated"])
def test_a_residual_network_learns_to_correct_the_baseline(corrected, form):
    train, val = splits(corrected, window=1)
    result = fit(train, val, FitConfig(form=form, epochs=10, patience=10, **QUICK))
    learned, baseline = evaluate(result.model, val)["mae_deg"], baseline_mae_deg(val)
    assert learned < 0.7 * baseline, (learned, baseline)
    assert result.history[-1]["train_loss"] < 0.7 * result.history[0]["train_loss"]
    # What fit selected on is what evaluate reports.
    assert np.radians(learned) == pytest.approx(result.best_val_mae_rad, rel=1e-5)


def test_geodesic_loss_and_shrinkage_train_a_gated_network(corrected):
    train, val = splits(corrected, window=1)
    config = FitConfig(form="gated", loss="geodesic", shrinkage=0.01, epochs=4, patience=4, **QUICK)
    result = fit(train, val, config)
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    assert evaluate(result.model, val)["mae_deg"] < baseline_mae_deg(val)


def test_the_squared_euler_loss_is_the_mean_squared_wrapped_error(corrected):
    # Independent of the loss code: numpy's wrapped difference, squared, per sample.
    rng = np.random.default_rng(3)
    predicted = rng.uniform(-np.pi, np.pi, (5, 6))
    target = predicted + rng.uniform(-0.5, 0.5, (5, 6)) + np.where(rng.random((5, 6)) < 0.3, 2 * np.pi, 0)
    error = np.angle(np.exp(1j * (predicted - target)))
    got = per_sample_loss(torch.from_numpy(predicted), None, None, torch.from_numpy(target),
                          form="absolute", loss="euler_mse").numpy()
    np.testing.assert_allclose(got, (error**2).mean(-1), rtol=1e-9, atol=1e-12)
    mae = per_sample_loss(torch.from_numpy(predicted), None, None, torch.from_numpy(target),
                          form="absolute", loss="euler").numpy()
    np.testing.assert_allclose(mae, np.abs(error).mean(-1), rtol=1e-9, atol=1e-12)
    # And it trains a gated network below the baseline.
    train, val = splits(corrected, window=1)
    result = fit(train, val, FitConfig(form="gated", loss="euler_mse", epochs=4, patience=4, **QUICK))
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    assert evaluate(result.model, val)["rmse_deg"] < baseline_rmse_deg(val)


def test_a_residual_form_is_refused_for_the_hybrid(corrected):
    spec = select(corrected.spec, window=1)
    train = load_split(corrected, "train", spec, "hybrid")
    with pytest.raises(ValueError, match="end-to-end"):
        build_network(train, FitConfig(form="gated"))


def test_lanes_cover_every_run_frame_once_and_start_where_runs_start():
    runs = [(0, 5), (7, 10), (10, 13), (20, 21)]
    index, starts, real = lanes_of(runs, 3, np.random.default_rng(0))
    frames = sorted(index[real].tolist())
    assert frames == [f for s, e in runs for f in range(s, e)]
    first = {s for s, _ in runs}
    for lane in range(3):
        for t in range(index.shape[1]):
            if not real[lane, t]:
                continue
            frame = index[lane, t]
            if frame in first:
                assert starts[lane, t], (lane, t)
            elif not starts[lane, t]:
                # Inside a run: the previous step of the lane is the previous frame.
                assert t > 0 and index[lane, t - 1] == frame - 1
        assert starts[lane, 0]


@pytest.fixture(scope="module")
def gru(corrected):
    train, val = splits(corrected, window=2)
    config = FitConfig(architecture="gru", epochs=6, patience=6, layers=2, width=16, batch_size=8,
                       sequence_length=32, learning_rate=1e-2, progress=False)
    return fit(train, val, config), val


def test_a_gru_trains(gru):
    result, val = gru
    losses = [r["train_loss"] for r in result.history]
    assert losses[-1] < 0.8 * losses[0], losses
    assert min(r["val_mae_rad"] for r in result.history[1:]) < result.history[0]["val_mae_rad"]


def test_streaming_a_gru_from_zero_equals_one_batch_sequence(gru):
    result, val = gru
    model = result.model
    runs = val.runs()
    assert len(runs) > len(val.trial_ids)  # absent frames split trials into several runs
    streamed = np.zeros((len(val.frames), 36), np.float32)
    with torch.no_grad():
        for start, end in runs:
            frames = np.arange(start, end)
            x = torch.from_numpy(val.frame_inputs(frames))
            # Frame by frame, as the estimator runs the exported step.
            state = torch.zeros(1, model.shape.state_len)
            for t in range(len(frames)):
                main, gate, state = model.step(x[t : t + 1], None, state)
                streamed[start + t] = main[0].numpy()
            # The whole run as one sequence, from the same zero state.
            whole, _, last = model.sequence(x[None], None)
            np.testing.assert_allclose(whole[0].numpy(), streamed[start:end], rtol=0, atol=1e-5)
            np.testing.assert_allclose(last.numpy(), state.numpy(), rtol=0, atol=1e-5)
    # What fit scores (runs grouped in lanes, 512-step chunks) is the same stream ...
    main, _ = predict(model, val)
    np.testing.assert_allclose(main, streamed[val.sample_frames], rtol=0, atol=1e-5)
    # ... and so is it in small chunks with the state carried between them.
    with torch.no_grad():
        chunked, _ = fitting._stream(model, val, lanes=2, steps=5)
    np.testing.assert_allclose(chunked[val.sample_frames], streamed[val.sample_frames], rtol=0, atol=1e-5)


def test_a_marked_start_restarts_the_state_inside_a_sequence(gru):
    result, val = gru
    model = result.model
    (a0, a1), (b0, b1) = val.runs()[:2]
    frames = np.concatenate([np.arange(a0, a1), np.arange(b0, b1)])
    starts = np.zeros((1, len(frames)), bool)
    starts[0, [0, a1 - a0]] = True
    with torch.no_grad():
        x = torch.from_numpy(val.frame_inputs(frames))[None]
        joined, _, _ = model.sequence(x, None, None, torch.from_numpy(starts))
        alone, _, _ = model.sequence(torch.from_numpy(val.frame_inputs(np.arange(b0, b1)))[None], None)
        carried, _, _ = model.sequence(x, None)
    np.testing.assert_allclose(joined[0, a1 - a0 :].numpy(), alone[0].numpy(), rtol=0, atol=1e-6)
    assert not np.allclose(carried[0, a1 - a0 :].numpy(), alone[0].numpy(), atol=1e-4)


def test_a_local_network_answers_each_joint_from_its_own_two_segments_only(corrected):
    """The joint-local architecture's premise: a joint's answer moves with its parent's and
    child's channels and with nothing else; the same trunk serves every joint."""
    train, val = splits(corrected, window=2)
    model = build_network(train, FitConfig(layers=2, width=16, architecture="local", form="absolute"))
    torch.manual_seed(3)
    x = torch.from_numpy(val.inputs(np.arange(8)))
    base, _ = model(x)
    channels = len(train.channels)
    hand = [c for c, name in enumerate(train.channels) if name.startswith("left_hand.")]
    assert hand, train.channels
    moved = x.clone()
    for t in range(2):
        moved[:, [t * channels + c for c in hand]] += 5.0 * torch.randn(8, len(hand))
    after, _ = model(moved)
    changed = (after - base).abs().unflatten(-1, (-1, 3)).amax(dim=(0, 2))
    joints = train.joint_names
    assert changed[joints.index("left_wrist")] > 1e-3
    others = [j for j, name in enumerate(joints) if name != "left_wrist"]
    assert torch.all(changed[others] == 0), dict(zip(joints, changed.tolist()))
    # One trunk for all joints: its size does not grow with the joints.
    first = model.trunk[0].in_features
    assert first == 2 * 2 * (channels // 13) + len(joints)


def test_the_local_architecture_refuses_an_unknown_skeleton(corrected):
    train, _ = splits(corrected, window=1)
    train.skeleton = "other_7"
    with pytest.raises(ValueError, match="other_7"):
        build_network(train, FitConfig(layers=1, width=4, architecture="local", form="gated"))


def test_a_local_network_on_the_2_imu_garment_reads_both_imus_of_its_two_segments():
    """The 2-IMU skeleton has the 13 segments and 12 joints of `default_13`: each joint's
    unit reads every channel of both IMUs on its parent and child, in every frame."""
    from training.model import JOINT_SEGMENTS, local_layout

    segments = sorted({s for pair in JOINT_SEGMENTS["default_13"].values() for s in pair})
    channels = [f"{s}.imu{k}.{c}" for s in segments for k in (0, 1) for c in ("qw", "qx", "ir")]
    joints = list(JOINT_SEGMENTS["default_13"])
    layout = local_layout(channels, 2, joints, "default_13_2imu", "joints")
    wrist = joints.index("left_wrist")
    read = {channels[i % len(channels)] for i in layout.indices[wrist]}
    assert read == {c for c in channels if c.split(".")[0] in ("left_forearm", "left_hand")}
    assert layout.indices.shape == (12, 2 * 2 * 2 * 3)
    assert (layout.indices[wrist] >= len(channels)).sum() == 12  # the second frame's
