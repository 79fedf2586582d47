"""The training loop: AdamW on the chosen loss, early stopping on the validation split.

The validation rule: after every epoch the model is scored on the ``validation`` split
(held-out motion and subjects) by the mean absolute wrapped Euler error of its *final*
answer (the composed rotation for residual forms), and the epoch with the lowest error is
kept; training stops after ``patience`` epochs without improvement. No test trial takes
part (``training.train`` cannot even open one).

An MLP trains on shuffled windows. A GRU trains with truncated back-propagation through
time: each epoch the runs of the training split (stretches of usable frames) are shuffled
and laid end to end into ``batch_size`` parallel lanes, which are cut into chunks of
``sequence_length`` frames; the state is carried from chunk to chunk (detached) and zeroed
where a run starts, exactly as the estimator zeroes it on a new calibration or after a
gap. It is scored on whole validation runs, streamed from a zero state as it is served.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from .dataset import WindowedSplit, channel_statistics
from .model import (
    ARCHITECTURES,
    FORMS,
    LOSSES,
    Network,
    NetworkShape,
    angle_metrics,
    answer,
    baseline_euler,
    local_layout,
    per_sample_loss,
)


# How training weighs its samples: as they come, or so that every (garment preset, motion
# source) group of the training split counts the same whatever its frames (the procedural
# patterns and daily activities hold most frames; arbitrary motion and real CMU clips are
# the motion the held-out categories look like).
BALANCES = ("none", "sources")
# What early stopping minimises on the validation split: the MAE over every sample (most of
# them procedural), or the mean over its (preset, source) groups of each group's MAE over
# the reference's on the same samples (the rotation chain for joint angles, no displacement
# for the hybrid): for an end-to-end network, the MAE counterpart of the joint-angle RMSE
# ratio the shipped form and its gate floors are chosen by (a hybrid's is of displacements).
VALIDATION_SCORES = ("mae", "source_ratio")


@dataclass
class FitConfig:
    layers: int = 4  # hidden dense layers (MLP) or stacked GRU cells
    width: int = 128  # units per layer
    epochs: int = 200  # upper bound; early stopping usually ends sooner
    patience: int = 10  # epochs without a better validation MAE before stopping
    min_delta: float = 1e-5  # rad: an improvement smaller than this does not count
    batch_size: int = 256  # samples (MLP) or parallel lanes (GRU)
    learning_rate: float = 1e-3  # Adam step size
    weight_decay: float = 0.0  # AdamW's decoupled weight-decay coefficient (0: plain Adam)
    input_noise: float = 0.0  # std of Gaussian noise added to training inputs, in channel stds
    seed: int = 0
    progress: bool = True  # tqdm bar per epoch and a line per epoch
    architecture: str = "mlp"  # mlp | gru | local
    form: str = "absolute"  # absolute | residual | gated (end-to-end only)
    loss: str = "euler"  # euler (Eq. 4, wrapped) | geodesic
    shrinkage: float = 0.0  # λ of λ · mean correction angle (residual forms)
    baseline_input: bool = False  # the network reads the baseline's joint rotations
    sequence_length: int = 64  # GRU: frames per truncated-BPTT chunk
    gate_bias: float = 0.0  # initial gate logit (σ(0) = 0.5)
    balance: str = "none"  # none | sources: every (preset, source) group weighs the same in the loss
    validation_score: str = "mae"  # mae | source_ratio: what early stopping minimises

    def __post_init__(self):
        for name in ("layers", "width", "epochs", "patience", "batch_size", "sequence_length"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate}")
        for name in ("weight_decay", "input_noise", "shrinkage"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be zero or positive, got {getattr(self, name)}")
        if not math.isfinite(self.gate_bias):
            raise ValueError(f"gate_bias must be finite, got {self.gate_bias}")
        for name, allowed in (
            ("architecture", ARCHITECTURES),
            ("form", FORMS),
            ("loss", LOSSES),
            ("balance", BALANCES),
            ("validation_score", VALIDATION_SCORES),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")


@dataclass
class FitResult:
    model: Network  # the best model, by the validation score
    best_epoch: int  # 1-based
    best_val_mae_rad: float  # the best epoch's validation MAE
    epochs_run: int
    stopped_early: bool
    interrupted: bool
    history: list[dict] = field(default_factory=list)  # per epoch: train loss, val MAE (rad)


def build_network(train: WindowedSplit, config: FitConfig) -> Network:
    """A fresh network for ``train``'s shapes, normalised by its statistics."""
    if config.form != "absolute" and train.baseline is None:
        raise ValueError(f"form {config.form} needs the baseline tensor (dataset format version 2)")
    if config.baseline_input and train.baseline is None:
        raise ValueError("the baseline input needs the baseline tensor (dataset format version 2)")
    joints = train.baseline.shape[1] // 4 if train.baseline is not None else train.targets.shape[1] // 3
    if config.form != "absolute" and (train.kind not in ("", "joints") or train.targets.shape[1] != 3 * joints):
        raise ValueError(f"form {config.form} is for end-to-end networks (--output e2e)")
    window = train.windows.shape[1]
    mean, std = channel_statistics(train)
    local = None
    if config.architecture == "local":
        if not train.channels or not train.joint_names:
            raise ValueError("the local architecture needs the split's channel and joint names")
        local = local_layout(train.channels, window, train.joint_names, train.skeleton, train.kind,
                             train.output_names)
    shape = NetworkShape(
        architecture=config.architecture,
        inputs=train.frames.shape[1] * window,
        outputs=train.targets.shape[1],
        joints=joints,
        layers=config.layers,
        width=config.width,
        form=config.form,
        baseline_input=config.baseline_input,
        local_inputs=0 if local is None else local.indices.shape[1],
        local_units=0 if local is None else len(local.indices),
    )
    return Network(shape, np.tile(mean, window), np.tile(std, window), config.gate_bias, local)


def _needs_baseline(model: Network) -> bool:
    return model.shape.baseline_input or model.shape.residual


def predict(model: Network, split: WindowedSplit, chunk: int = 8192) -> tuple[np.ndarray, np.ndarray | None]:
    """The main output and gate logits at every sample, as the estimator computes them:
    MLP per window; GRU streamed over each run from a zero state."""
    model.eval()
    outputs, gates = [], []
    baseline = split.baseline if _needs_baseline(model) else None
    with torch.no_grad():
        if model.shape.architecture == "gru":
            main, gate = _stream(model, split)
            return main[split.sample_frames], None if gate is None else gate[split.sample_frames]
        for start in range(0, len(split), chunk):
            rows = np.arange(start, min(start + chunk, len(split)))
            b = None if baseline is None else torch.from_numpy(split.baselines(rows))
            main, gate = model(torch.from_numpy(split.inputs(rows)), b)
            outputs.append(main.numpy())
            if gate is not None:
                gates.append(gate.numpy())
    if not outputs:
        empty = np.zeros((0, model.shape.outputs), np.float32)
        return empty, (np.zeros((0, model.shape.joints), np.float32) if model.shape.gated else None)
    return np.concatenate(outputs), (np.concatenate(gates) if gates else None)


def _stream(model: Network, split: WindowedSplit, lanes: int = 64, steps: int = 512):
    """GRU outputs at every frame of every run (zeros elsewhere), each run from zero."""
    frames = len(split.frames)
    main = np.zeros((frames, model.shape.outputs), np.float32)
    gate = np.zeros((frames, model.shape.joints), np.float32) if model.shape.gated else None
    runs = sorted(split.runs(), key=lambda r: r[1] - r[0])
    for first in range(0, len(runs), lanes):
        group = runs[first : first + lanes]
        longest = max(end - start for start, end in group)
        index = np.zeros((len(group), longest), np.int64)
        mask = np.zeros((len(group), longest), bool)
        for lane, (start, end) in enumerate(group):
            index[lane, : end - start] = np.arange(start, end)
            mask[lane, : end - start] = True
        state = None
        for t0 in range(0, longest, steps):
            idx = index[:, t0 : t0 + steps]
            x = torch.from_numpy(split.frame_inputs(idx))
            b = torch.from_numpy(split.baseline[idx]) if _needs_baseline(model) else None
            out, g, state = model.sequence(x, b, state)
            keep = mask[:, t0 : t0 + steps]
            main[idx[keep]] = out.numpy()[keep]
            if gate is not None:
                gate[idx[keep]] = g.numpy()[keep]
    return main, gate


def final_answer(model: Network, split: WindowedSplit) -> np.ndarray:
    """The final Euler answer ``[samples, outputs]`` (rad) at every sample."""
    main, gate = predict(model, split)
    if not model.shape.residual:
        return main
    with torch.no_grad():
        return answer(
            torch.from_numpy(main),
            None if gate is None else torch.from_numpy(gate),
            torch.from_numpy(split.baselines()),
            model.shape.form,
        ).numpy()


def evaluate(model: Network, split: WindowedSplit) -> dict[str, float]:
    return angle_metrics(final_answer(model, split), split.outputs())


def _abs_error(predicted: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Wrapped absolute error per sample, averaged over the output angles (rad)."""
    return np.abs(np.arctan2(np.sin(predicted - target), np.cos(predicted - target))).mean(-1)


def reference_answer(split: WindowedSplit) -> np.ndarray:
    """What a learned answer is measured against: the rotation chain's joint angles for an
    end-to-end network (the split's baseline), no displacement at all for the hybrid."""
    if split.kind == "displacement":
        return np.zeros_like(split.outputs())
    return baseline_euler(split.baselines())


class ValidationScore:
    """The early-stopping score of a model on the validation split (lower is better), with
    what it needs of the split computed once: the MAE, or the mean over (preset, source)
    groups of the group's MAE over the reference's (see ``VALIDATION_SCORES``)."""

    def __init__(self, split: WindowedSplit, rule: str):
        if rule not in VALIDATION_SCORES:
            raise ValueError(f"validation score must be one of {VALIDATION_SCORES}, got {rule!r}")
        self.split, self.rule = split, rule
        if rule == "source_ratio":
            if split.kind != "displacement" and split.baseline is None:
                raise ValueError("the source_ratio score needs the baseline tensor (dataset format version 2)")
            reference = _abs_error(reference_answer(split), split.outputs())
            samples = split.group_samples()
            self.groups = [(rows, float(reference[rows].mean())) for rows in samples.values()]
            flat = [group for group, (_, mae) in zip(samples, self.groups) if not mae > 0]
            if flat:
                raise ValueError(f"the reference answers validation group(s) {flat} exactly: no ratio to score")

    def __call__(self, model: Network) -> tuple[float, float]:
        """(score, MAE in rad) of ``model``."""
        error = _abs_error(final_answer(model, self.split), self.split.outputs())
        mae = float(error.mean())
        if self.rule == "mae":
            return mae, mae
        return float(np.mean([error[rows].mean() / reference for rows, reference in self.groups])), mae


def fit(train: WindowedSplit, val: WindowedSplit, config: FitConfig, on_epoch=None) -> FitResult:
    """Trains a network; returns the epoch with the lowest validation MAE. Ctrl-C ends
    training after the current batch and still returns the best model so far.
    ``on_epoch(epoch, record)`` is called after each epoch (for tests and the sweep)."""
    if len(train) == 0 or len(val) == 0:
        raise ValueError(f"need training and validation samples, got {len(train)} and {len(val)}")
    torch.manual_seed(config.seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(config.seed)
    model = build_network(train, config)
    # AdamW with weight_decay 0 is Adam.
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    # Noise in raw units: input_noise channel standard deviations, for every frame of the window.
    noise_std = model.std * config.input_noise
    noise = torch.Generator().manual_seed(config.seed)
    epoch_fn = _gru_epoch if config.architecture == "gru" else _mlp_epoch
    score = ValidationScore(val, config.validation_score)
    # Per training frame, its weight in the loss (all ones unless balanced).
    weights = train.frame_weights() if config.balance == "sources" else np.ones(len(train.frames), np.float32)

    best = (math.inf, 0, copy.deepcopy(model.state_dict()), math.inf)
    history: list[dict] = []
    stale = 0
    interrupted = stopped_early = False
    epoch = 0
    try:
        for epoch in range(1, config.epochs + 1):
            model.train()
            train_loss = epoch_fn(model, optimiser, train, weights, config, rng, noise, noise_std, epoch)
            val_score, val_mae = score(model)
            record = {"epoch": epoch, "train_loss": train_loss, "val_mae_rad": val_mae, "val_score": val_score}
            history.append(record)
            improved = val_score < best[0] - config.min_delta
            if improved:
                best = (val_score, epoch, copy.deepcopy(model.state_dict()), val_mae)
                stale = 0
            else:
                stale += 1
            if config.progress:
                mark = " (best)" if improved else ""
                ratio = f", val source ratio {val_score:.4f}" if config.validation_score == "source_ratio" else ""
                print(
                    f"epoch {epoch:3d}: train loss {train_loss:.4f}, val MAE {val_mae:.4f} rad{ratio}{mark}",
                    flush=True,
                )
            if on_epoch is not None:
                on_epoch(epoch, record)
            if stale >= config.patience:
                stopped_early = True
                break
    except KeyboardInterrupt:
        interrupted = True
        if config.progress:
            print(f"\ninterrupted in epoch {epoch}; keeping the best model so far", flush=True)
    if best[1] == 0:
        if interrupted or not history:
            raise KeyboardInterrupt("interrupted before the first epoch finished")
        # Not one epoch had a finite validation error: the fit diverged (NaN).
        raise ValueError(
            f"training diverged: the validation MAE was never finite in {len(history)} epochs "
            f"(last {history[-1]['val_mae_rad']}); lower the learning rate"
        )
    model.load_state_dict(best[2])
    model.eval()
    return FitResult(
        model=model,
        best_epoch=best[1],
        best_val_mae_rad=best[3],
        epochs_run=len(history),
        stopped_early=stopped_early,
        interrupted=interrupted,
        history=history,
    )


def _bar(iterable, config: FitConfig, epoch: int):
    # disable=None: a bar on a terminal, none in a log file (the epoch lines remain).
    return tqdm(iterable, desc=f"epoch {epoch}", leave=False, disable=None if config.progress else True)


def _loss(model, main, gate, baseline, target, config):
    return per_sample_loss(
        main, gate, baseline, target, form=config.form, loss=config.loss, shrinkage=config.shrinkage
    )


def _mlp_epoch(model, optimiser, train, weights, config, rng, noise, noise_std, epoch) -> float:
    order = rng.permutation(len(train))
    needs_baseline = _needs_baseline(model)
    bar = _bar(range(0, len(order), config.batch_size), config, epoch)
    total, seen = 0.0, 0
    for start in bar:
        rows = order[start : start + config.batch_size]
        x = torch.from_numpy(train.inputs(rows))
        if config.input_noise > 0:
            x = x + torch.randn(x.shape, generator=noise) * noise_std
        b = torch.from_numpy(train.baselines(rows)) if needs_baseline else None
        main, gate = model(x, b)
        weight = torch.from_numpy(weights[train.sample_frames[rows]])
        loss = (_loss(model, main, gate, b, torch.from_numpy(train.outputs(rows)), config) * weight).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        total += loss.item() * len(rows)
        seen += len(rows)
        bar.set_postfix(loss=f"{total / seen:.4f}")
    return total / seen


def lanes_of(runs: list[tuple[int, int]], lanes: int, rng: np.random.Generator):
    """The frames of ``runs``, shuffled and laid end to end into ``lanes`` rows:
    (frame index ``[lanes, length]``, starts ``[lanes, length]`` bool, real ``[lanes,
    length]`` bool). A run cut by a lane's end continues as a new run (from zero) in the
    next lane; padding at the end of the last lanes repeats frame 0 and is not real."""
    order = rng.permutation(len(runs))
    pieces = [np.arange(*runs[i]) for i in order]
    stream = np.concatenate(pieces)
    first = np.zeros(len(stream), bool)
    first[np.cumsum([0] + [len(p) for p in pieces[:-1]])] = True
    length = -(-len(stream) // lanes)
    pad = lanes * length - len(stream)
    index = np.concatenate([stream, np.zeros(pad, np.int64)]).reshape(lanes, length)
    starts = np.concatenate([first, np.ones(pad, bool)]).reshape(lanes, length)
    starts[:, 0] = True
    real = np.concatenate([np.ones(len(stream), bool), np.zeros(pad, bool)]).reshape(lanes, length)
    return index, starts, real


def _gru_epoch(model, optimiser, train, weights, config, rng, noise, noise_std, epoch) -> float:
    index, starts, real = lanes_of(train.runs(), config.batch_size, rng)
    weight_all = (real & train.valid[index]) * weights[index]
    needs_baseline = _needs_baseline(model)
    state = None
    total, seen = 0.0, 0
    bar = _bar(range(0, index.shape[1], config.sequence_length), config, epoch)
    for t0 in bar:
        chunk = slice(t0, t0 + config.sequence_length)
        idx = index[:, chunk]
        x = torch.from_numpy(train.frame_inputs(idx))
        if config.input_noise > 0:
            x = x + torch.randn(x.shape, generator=noise) * noise_std
        b = torch.from_numpy(train.baseline[idx]) if needs_baseline else None
        main, gate, state = model.sequence(x, b, state, torch.from_numpy(starts[:, chunk]))
        state = state.detach()
        weight = torch.from_numpy(weight_all[:, chunk].astype(np.float32))
        count = float(weight.sum())
        if count == 0:
            continue
        target = torch.from_numpy(train.targets[idx])
        loss = (_loss(model, main, gate, b, target, config) * weight).sum() / count
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        total += loss.item() * count
        seen += count
        bar.set_postfix(loss=f"{total / max(seen, 1):.4f}")
    return total / max(seen, 1)
