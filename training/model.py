"""The networks of the paper and their loss.

Both methods use the same multilayer perceptron (Sec. "Setup and hyper-parameters"):
dense layers with ReLU after each, Xavier-normal initialisation, trained with the mean
absolute error of Eq. 4, (1/3m) Σ |ŷ_i − y_i|. The only difference between the hybrid
and end-to-end networks is what the outputs mean (displacements or joint angles).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn


class Mlp(nn.Module):
    """``layers`` hidden dense layers of ``width`` units with ReLU, then a linear output."""

    def __init__(self, inputs: int, outputs: int, layers: int = 4, width: int = 128):
        super().__init__()
        if layers < 1 or width < 1:
            raise ValueError(f"need at least one hidden layer of one unit, got {layers} x {width}")
        stack: list[nn.Module] = []
        size = inputs
        for _ in range(layers):
            stack += [nn.Linear(size, width), nn.ReLU()]
            size = width
        stack.append(nn.Linear(size, outputs))
        self.net = nn.Sequential(*stack)
        for module in self.net:
            if isinstance(module, nn.Linear):
                nn.init.xavier_normal_(module.weight)
                nn.init.zeros_(module.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Normalised(nn.Module):
    """The exported graph: per-channel standardisation, then the network. Keeping the
    statistics inside the model means the server feeds raw features and cannot pair a
    model with the wrong statistics."""

    def __init__(self, network: Mlp, mean: np.ndarray, std: np.ndarray):
        super().__init__()
        self.network = network
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network((x - self.mean) / self.std)


def wrap_angle(difference: torch.Tensor) -> torch.Tensor:
    """Angle differences wrapped to (−π, π], as docs/conventions.md wants errors wrapped."""
    return torch.atan2(torch.sin(difference), torch.cos(difference))


def wrapped_mae(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4 with each angle error wrapped, so ±π is no error (the gradient is 1 almost
    everywhere, as for the plain MAE)."""
    return wrap_angle(predicted - target).abs().mean()


def angle_metrics(predicted: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """Wrapped Euler-angle errors over every output angle, in degrees."""
    error = np.degrees(np.arctan2(np.sin(predicted - target), np.cos(predicted - target)))
    return {
        "mae_deg": float(np.abs(error).mean()) if error.size else math.nan,
        "rmse_deg": float(np.sqrt((error**2).mean())) if error.size else math.nan,
        "samples": int(len(error)),
    }
