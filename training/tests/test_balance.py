"""Balancing the training loss over motion sources and stopping on the source-balanced
validation ratio (``--balance sources``, ``--validation-score source_ratio``)."""

import numpy as np
import pytest

from training.dataset import Dataset, load_split
from training.fit import FitConfig, ValidationScore, evaluate, final_answer, fit
from training.model import baseline_euler
from training.spec import select
from training.synthetic import make_learnable_dataset
from training.train import main as train_main

QUICK = dict(layers=2, width=64, batch_size=128, learning_rate=3e-3, progress=False)
MAJORITY, MINORITY = ("loose", "pattern"), ("loose", "cmu")


@pytest.fixture(scope="module")
def root(tmp_path_factory, full_spec):
    root = tmp_path_factory.mktemp("balance")
    spec = select(full_spec, imus_per_segment=1, ir=False, orientation="none")
    make_learnable_dataset(root, spec, trials_per_split={"train": 24, "validation": 8}, frames=160, lag=1, invalid_every=40)
    return root


def split(root, name, window=2, output="e2e"):
    dataset = Dataset.open(root)
    return load_split(dataset, name, select(dataset.spec, window=window), output)


def wrapped(a):
    return np.abs(np.arctan2(np.sin(a), np.cos(a)))


def test_every_source_weighs_the_same_whatever_its_frames(root):
    train = split(root, "train")
    # 18 trials of one source, 6 of another: by frames the first weighs three times more.
    train.groups = [MAJORITY] * 18 + [MINORITY] * 6
    weights = train.frame_weights()
    per_sample = weights[train.sample_frames]
    minority = train.sample_trials >= 18
    assert per_sample[minority].sum() == pytest.approx(per_sample[~minority].sum(), rel=1e-5)
    assert per_sample.mean() == pytest.approx(1.0, rel=1e-5)
    assert per_sample[minority][0] == pytest.approx(3 * per_sample[~minority][0], rel=1e-5)
    # Frames that are no sample (window incomplete, no target) weigh nothing.
    others = np.setdiff1d(np.arange(len(train.frames)), train.sample_frames)
    assert len(others) and not weights[others].any()
    # One source: every sample weighs 1, the unbalanced loss.
    train.groups = [MAJORITY] * 24
    assert np.allclose(train.frame_weights()[train.sample_frames], 1.0)


def test_balanced_training_fits_a_source_that_holds_few_frames(root):
    """One large source whose every angle is 0 and two small ones where it is 0.8 rad, for
    inputs of one distribution: the answer that minimises the MAE is the weighted median,
    the large source's by frames, the small sources' when every source weighs the same.
    (Stopped on the training split's own source ratio, so that validation does not pick
    the epoch.)"""
    errors = {}
    for balance in ("none", "sources"):
        train = split(root, "train")
        train.groups = [MAJORITY] * 16 + [MINORITY] * 4 + [("loose", "arbitrary")] * 4
        small = np.isin(train.frame_trials, np.arange(16, 24))
        train.targets[:] = np.where(small[:, None], 0.8, 0.0)
        config = FitConfig(epochs=6, patience=6, balance=balance, validation_score="source_ratio", **QUICK)
        result = fit(train, train, config)
        rows = np.flatnonzero(train.sample_trials >= 16)
        predicted = final_answer(result.model, train)[rows]
        errors[balance] = float(wrapped(predicted - train.outputs(rows)).mean())
    assert errors["sources"] < 0.5 * errors["none"], errors


def test_the_source_ratio_is_the_mean_of_each_sources_error_over_the_rotation_chains(root):
    train, val = split(root, "train"), split(root, "validation")
    val.groups = [MAJORITY] * 6 + [MINORITY] * 2
    result = fit(train, val, FitConfig(epochs=2, patience=2, **QUICK))
    score, mae = ValidationScore(val, "source_ratio")(result.model)
    target = val.outputs()
    error = wrapped(final_answer(result.model, val) - target).mean(-1)
    chain = wrapped(baseline_euler(val.baselines()) - target).mean(-1)
    minority = val.sample_trials >= 6
    expected = np.mean([error[m].mean() / chain[m].mean() for m in (~minority, minority)])
    assert score == pytest.approx(expected, rel=1e-5)
    assert mae == pytest.approx(np.radians(evaluate(result.model, val)["mae_deg"]), rel=1e-5)
    # The plain rule scores the MAE itself.
    assert ValidationScore(val, "mae")(result.model) == pytest.approx((mae, mae), rel=1e-6)


def test_a_hybrid_ratio_is_measured_against_no_displacement(root):
    train, val = split(root, "train", output="hybrid"), split(root, "validation", output="hybrid")
    result = fit(train, val, FitConfig(epochs=1, patience=1, **QUICK))
    score, _ = ValidationScore(val, "source_ratio")(result.model)
    target = val.outputs()
    error = wrapped(final_answer(result.model, val) - target).mean()
    assert score == pytest.approx(error / wrapped(target).mean(), rel=1e-5)


def test_early_stopping_keeps_the_epoch_of_the_best_source_ratio(root):
    train, val = split(root, "train"), split(root, "validation")
    val.groups = [MAJORITY] * 6 + [MINORITY] * 2
    config = FitConfig(epochs=6, patience=6, form="residual", validation_score="source_ratio", **QUICK)
    result = fit(train, val, config)
    best = min(result.history, key=lambda record: record["val_score"])
    assert result.best_epoch == best["epoch"]
    assert result.best_val_mae_rad == pytest.approx(best["val_mae_rad"])
    assert ValidationScore(val, "source_ratio")(result.model)[0] == pytest.approx(best["val_score"], rel=1e-5)


def test_the_flags_reach_the_model_card(root, tmp_path, capsys):
    out = tmp_path / "balanced.onnx"
    code = train_main([
        "--data", str(root), "--output", "e2e", "--out", str(out), "--window", "2", "--layers", "1",
        "--width", "16", "--epochs", "1", "--quiet", "--form", "gated",
        "--balance", "sources", "--validation-score", "source_ratio",
    ])
    assert code == 0, capsys.readouterr().err
    card = out.with_suffix(".md").read_text()
    assert "group of the training split counts the same" in card
    assert "early stopping on the validation score: the mean over (garment preset, motion source)" in card
    assert "MAE over the rotation chain's, patience" in card
    with pytest.raises(SystemExit) as refused:
        train_main(["--data", str(root), "--output", "e2e", "--out", str(out), "--balance", "frames"])
    assert refused.value.code == 2


def test_unknown_rules_are_refused():
    with pytest.raises(ValueError, match="balance"):
        FitConfig(balance="frames")
    with pytest.raises(ValueError, match="validation_score"):
        FitConfig(validation_score="rmse")
