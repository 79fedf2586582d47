"""The training loop: Adam on Eq. 4's MAE, early stopping on validation MAE."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from .dataset import WindowedSplit, channel_statistics
from .model import Mlp, Normalised, angle_metrics, wrapped_mae


@dataclass
class FitConfig:
    layers: int = 4  # hidden dense layers
    width: int = 128  # units per hidden layer
    epochs: int = 200  # upper bound; early stopping usually ends sooner
    patience: int = 10  # epochs without a better validation MAE before stopping
    min_delta: float = 1e-5  # rad: an improvement smaller than this does not count
    batch_size: int = 256  # samples
    learning_rate: float = 1e-3  # Adam step size
    weight_decay: float = 0.0  # AdamW's decoupled weight-decay coefficient (0: plain Adam)
    input_noise: float = 0.0  # std of Gaussian noise added to training inputs, in channel stds
    seed: int = 0
    progress: bool = True  # tqdm bar per epoch and a line per epoch

    def __post_init__(self):
        for name in ("layers", "width", "epochs", "patience", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate}")
        for name in ("weight_decay", "input_noise"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be zero or positive, got {getattr(self, name)}")


@dataclass
class FitResult:
    model: Normalised  # the best model, by validation MAE
    best_epoch: int  # 1-based
    best_val_mae_rad: float
    epochs_run: int
    stopped_early: bool
    interrupted: bool
    history: list[dict] = field(default_factory=list)  # per epoch: train/val MAE (rad)


def predict(model: torch.nn.Module, split: WindowedSplit, chunk: int = 8192) -> np.ndarray:
    model.eval()
    outputs = []
    with torch.no_grad():
        for start in range(0, len(split), chunk):
            rows = np.arange(start, min(start + chunk, len(split)))
            outputs.append(model(torch.from_numpy(split.inputs(rows))).numpy())
    if not outputs:
        return np.zeros((0, split.targets.shape[1]), np.float32)
    return np.concatenate(outputs)


def evaluate(model: torch.nn.Module, split: WindowedSplit) -> dict[str, float]:
    return angle_metrics(predict(model, split), split.outputs())


def _val_mae(model: torch.nn.Module, split: WindowedSplit) -> float:
    predicted = torch.from_numpy(predict(model, split))
    return float(wrapped_mae(predicted, torch.from_numpy(split.outputs())))


def fit(train: WindowedSplit, val: WindowedSplit, config: FitConfig, on_epoch=None) -> FitResult:
    """Trains a network; returns the epoch with the lowest validation MAE. Ctrl-C ends
    training after the current batch and still returns the best model so far.
    ``on_epoch(epoch, record)`` is called after each epoch (for tests and the sweep)."""
    if len(train) == 0 or len(val) == 0:
        raise ValueError(f"need training and validation samples, got {len(train)} and {len(val)}")
    torch.manual_seed(config.seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(config.seed)
    mean, std = channel_statistics(train)
    window = train.windows.shape[1]
    network = Mlp(
        train.frames.shape[1] * window, train.targets.shape[1], config.layers, config.width
    )
    model = Normalised(network, np.tile(mean, window), np.tile(std, window))
    # AdamW with weight_decay 0 is Adam.
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    # Noise in raw units: input_noise channel standard deviations, for every frame of the window.
    noise_std = torch.from_numpy(np.tile(std, window).astype(np.float32)) * config.input_noise
    noise = torch.Generator().manual_seed(config.seed)

    best = (math.inf, 0, copy.deepcopy(model.state_dict()))
    history: list[dict] = []
    stale = 0
    interrupted = stopped_early = False
    epoch = 0
    try:
        for epoch in range(1, config.epochs + 1):
            model.train()
            order = rng.permutation(len(train))
            batches = range(0, len(order), config.batch_size)
            # disable=None: a bar on a terminal, none in a log file (the epoch lines remain).
            bar = tqdm(batches, desc=f"epoch {epoch}", leave=False, disable=None if config.progress else True)
            total, seen = 0.0, 0
            for start in bar:
                rows = order[start : start + config.batch_size]
                x = torch.from_numpy(train.inputs(rows))
                if config.input_noise > 0:
                    x = x + torch.randn(x.shape, generator=noise) * noise_std
                y = torch.from_numpy(train.outputs(rows))
                loss = wrapped_mae(model(x), y)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                total += loss.item() * len(rows)
                seen += len(rows)
                bar.set_postfix(mae=f"{total / seen:.4f}")
            val_mae = _val_mae(model, val)
            record = {"epoch": epoch, "train_mae_rad": total / seen, "val_mae_rad": val_mae}
            history.append(record)
            improved = val_mae < best[0] - config.min_delta
            if improved:
                best = (val_mae, epoch, copy.deepcopy(model.state_dict()))
                stale = 0
            else:
                stale += 1
            if config.progress:
                mark = " (best)" if improved else ""
                print(
                    f"epoch {epoch:3d}: train MAE {record['train_mae_rad']:.4f} rad, "
                    f"val MAE {val_mae:.4f} rad{mark}",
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
        raise KeyboardInterrupt("interrupted before the first epoch finished")
    model.load_state_dict(best[2])
    model.eval()
    return FitResult(
        model=model,
        best_epoch=best[1],
        best_val_mae_rad=best[0],
        epochs_run=len(history),
        stopped_early=stopped_early,
        interrupted=interrupted,
        history=history,
    )
