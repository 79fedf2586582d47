"""The networks, the rotation algebra they are trained through, and their losses.

The paper (Sec. "Setup and hyper-parameters") uses one multilayer perceptron for both
methods: dense layers with ReLU after each, Xavier-normal initialisation, trained with the
mean absolute error of Eq. 4, (1/3m) Σ |ŷ_i − y_i|; the hybrid (method 1) predicts
displacements, end-to-end (method 2) joint angles, both as Euler angles.

Beyond the paper, all optional and recorded in the model's metadata:

- **Residual form** (``form="residual"``): the end-to-end network predicts a rotation
  vector ``r_j`` per joint and the answer is ``q_j = q_baseline_j · exp(r_j)``, the
  baseline being Eq. 2 with the calibration (the ``baseline`` tensor of the dataset, which
  the estimator computes beside it). Its last layer starts at zero, so an untrained network
  *is* the baseline, as the hybrid is for displacements.
- **Gated form** (``form="gated"``): a second head gives a logit ``c_j`` per joint and
  ``q_j = q_baseline_j · exp(σ(c_j) · r_j)``: a per-joint confidence, trained end to end on
  the composed rotation, that pulls the answer back to the baseline where the network is
  unsure. ``shrinkage`` adds λ · mean ‖σ(c) · r‖ (rad) to the loss, a prior that the
  correction is small.
- **Baseline input**: the network may read the baseline's ``q_parent_child`` (w ≥ 0) beside
  the raw features — the calibration in a form the network can use.
- **Recurrent architecture** (``architecture="gru"``): a causal GRU (an unrolled cell,
  exported as plain MatMul/Sigmoid/Tanh that tract runs) whose state the estimator carries
  from frame to frame; trained with truncated back-propagation through time.
- **Local architecture** (``architecture="local"``): one small MLP shared by every unit
  — each joint of an end-to-end network, each segment of a hybrid one — reads only that
  unit's two segments (a joint's parent and child; a segment and its parent), their IMU,
  IR and orientation channels over the window, with ``baseline_input`` the baseline
  rotation of its joint, and a one-hot of the unit; it cannot learn a whole-body motion,
  only how a garment's sensors on two neighbouring segments mislead the rotation chain.
- **Rotation-aware loss** (``loss="geodesic"``): the geodesic angle between the answer and
  the true rotation instead of Eq. 4's wrapped Euler MAE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

ARCHITECTURES = ("mlp", "gru", "local")
FORMS = ("absolute", "residual", "gated")
LOSSES = ("euler", "euler_mse", "geodesic")

# Each joint's (parent, child) segments on the `default_13` skeleton, rooted at the head
# (mocap_kinematics::Skeleton::default_13, docs/conventions.md), in the skeleton's joint order.
JOINT_SEGMENTS = {
    "default_13": {
        "neck": ("head", "chest"),
        "lower_back": ("chest", "pelvis"),
        "left_shoulder": ("chest", "left_upper_arm"),
        "left_elbow": ("left_upper_arm", "left_forearm"),
        "left_wrist": ("left_forearm", "left_hand"),
        "right_shoulder": ("chest", "right_upper_arm"),
        "right_elbow": ("right_upper_arm", "right_forearm"),
        "right_wrist": ("right_forearm", "right_hand"),
        "left_hip": ("pelvis", "left_thigh"),
        "left_knee": ("left_thigh", "left_shank"),
        "right_hip": ("pelvis", "right_thigh"),
        "right_knee": ("right_thigh", "right_shank"),
    }
}
# The 2-IMU garment has the same segments and joints; a unit reads both IMUs of its segments.
JOINT_SEGMENTS["default_13_2imu"] = JOINT_SEGMENTS["default_13"]


@dataclass(frozen=True)
class LocalLayout:
    """Where each unit of a local network reads and what it answers: the joints of an
    end-to-end network, the segments of a hybrid one."""

    indices: np.ndarray  # [units, window × unit channels] into a flattened window
    baseline_joints: np.ndarray  # [units] the joint whose baseline rotation a unit reads


def local_layout(channels: list[str], window: int, joints: list[str], skeleton: str, kind: str,
                 outputs: list[str] | None = None) -> LocalLayout:
    """The units of a local network over a flattened window (oldest frame first,
    ``channels`` per frame). End-to-end (``kind="joints"``): one unit per joint, reading its
    parent's and child's segments. Hybrid (``"displacement"``): one unit per segment,
    reading it and its parent (the root head: the chest) and answering its IMUs'
    displacements, which ``outputs`` must list segment by segment."""
    if skeleton not in JOINT_SEGMENTS:
        raise ValueError(f"the local architecture knows no joint segments of skeleton {skeleton!r}")
    table = JOINT_SEGMENTS[skeleton]
    for joint in joints:
        if joint not in table:
            raise ValueError(f"joint {joint!r} is not a joint of skeleton {skeleton!r}")
    if kind == "joints":
        units = [(table[j], j) for j in joints]
    elif kind == "displacement":
        # Each segment with its parent and the joint between them; the root (the head) has
        # no parent and pairs with the child of the first joint (the chest, the neck).
        root, first_child = table[joints[0]]
        above = {child: (parent, joint) for joint, (parent, child) in table.items()}
        above[root] = (first_child, joints[0])
        segments = [root] + [table[j][1] for j in joints]
        units = [((s, above[s][0]), above[s][1]) for s in segments]
        if outputs is None or len(outputs) % len(segments):
            raise ValueError("a local hybrid needs its displacement outputs, a whole number per segment")
        per_unit = len(outputs) // len(segments)
        owners = [name.split(".", 1)[0] for name in outputs]
        if owners != [s for s in segments for _ in range(per_unit)]:
            raise ValueError("the displacement outputs are not laid out segment by segment")
    else:
        raise ValueError(f"the local architecture answers joints or displacements, not {kind!r}")
    rows = []
    for pair, _ in units:
        picked = [c for c, name in enumerate(channels) if name.split(".", 1)[0] in pair]
        rows.append([t * len(channels) + c for t in range(window) for c in picked])
    if len({len(r) for r in rows}) != 1 or not rows[0]:
        raise ValueError("every unit's segments need the same, non-zero number of channels")
    return LocalLayout(
        indices=np.asarray(rows, np.int64),
        baseline_joints=np.asarray([joints.index(j) for _, j in units], np.int64),
    )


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
    """The paper's network as exported before the residual forms: per-channel
    standardisation, then an :class:`Mlp`. Kept for fixtures of known weights."""

    def __init__(self, network: Mlp, mean: np.ndarray, std: np.ndarray):
        super().__init__()
        self.network = network
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.network((x - self.mean) / self.std)


class GruCell(nn.Module):
    """torch.nn.GRUCell's equations, written out so the export is MatMul/Sigmoid/Tanh:
    r = σ(W_r x + U_r h), z = σ(W_z x + U_z h), n = tanh(W_n x + r ⊙ U_n h),
    h' = (1 − z) ⊙ n + z ⊙ h."""

    def __init__(self, inputs: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.input = nn.Linear(inputs, 3 * hidden)
        self.recurrent = nn.Linear(hidden, 3 * hidden)
        nn.init.xavier_normal_(self.input.weight)
        for k in range(3):
            nn.init.orthogonal_(self.recurrent.weight[k * hidden : (k + 1) * hidden])
        nn.init.zeros_(self.input.bias)
        nn.init.zeros_(self.recurrent.bias)

    def forward(self, projected: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """``projected`` is ``self.input(x)`` (computed for a whole chunk at once)."""
        H = self.hidden
        u = self.recurrent(h)
        r = torch.sigmoid(projected[..., :H] + u[..., :H])
        z = torch.sigmoid(projected[..., H : 2 * H] + u[..., H : 2 * H])
        n = torch.tanh(projected[..., 2 * H :] + r * u[..., 2 * H :])
        return (1 - z) * n + z * h


@dataclass(frozen=True)
class NetworkShape:
    """What a :class:`Network` reads, computes and gives."""

    architecture: str  # mlp | gru
    inputs: int  # window × channels_per_frame
    outputs: int  # main output: 3 per IMU (hybrid) or per joint (e2e)
    joints: int
    layers: int = 4
    width: int = 128
    form: str = "absolute"  # absolute | residual | gated (e2e only)
    baseline_input: bool = False
    local_inputs: int = 0  # local: inputs per unit (window × its segments' channels)
    local_units: int = 0  # local: joints (end-to-end) or segments (hybrid)

    def __post_init__(self):
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {self.architecture!r}")
        if self.form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {self.form!r}")
        if self.architecture == "local" and (
            self.local_inputs < 1 or self.local_units < 1 or self.outputs % self.local_units
        ):
            raise ValueError("the local architecture answers the same number of values per unit")
        if self.architecture == "local" and self.gated and self.local_units != self.joints:
            raise ValueError("a gated local network has one unit per joint")
        if self.layers < 1 or self.width < 1:
            raise ValueError(f"need at least one layer of one unit, got {self.layers} x {self.width}")

    @property
    def residual(self) -> bool:
        return self.form in ("residual", "gated")

    @property
    def gated(self) -> bool:
        return self.form == "gated"

    @property
    def state_len(self) -> int:
        return self.layers * self.width if self.architecture == "gru" else 0

    @property
    def baseline_len(self) -> int:
        return 4 * self.joints if self.baseline_input else 0

    def describe(self) -> str:
        return f"{self.architecture} {self.layers}x{self.width}"


class Network(nn.Module):
    """The exported graph: per-channel standardisation of the raw features (statistics
    inside the model, so the service feeds raw features and cannot pair a model with the
    wrong statistics), the optional baseline input, an MLP trunk or a stack of GRU cells,
    the main head and, gated, the gate head."""

    def __init__(
        self,
        shape: NetworkShape,
        mean: np.ndarray,
        std: np.ndarray,
        gate_bias: float = 0.0,
        local: LocalLayout | None = None,
    ):
        super().__init__()
        self.shape = shape
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))
        size = shape.inputs + shape.baseline_len
        if shape.architecture == "local":
            if local is None or local.indices.shape != (shape.local_units, shape.local_inputs):
                raise ValueError(f"the local architecture needs [{shape.local_units}, {shape.local_inputs}] indices")
            indices, shift, scale = local.indices, mean, std
            if shape.baseline_input:
                # The baseline joins the window, each unit reading its joint's four values
                # after its own channels; standardised by a shift of 0 and a scale of 1.
                quaternion = shape.inputs + 4 * local.baseline_joints[:, None] + np.arange(4)
                indices = np.concatenate([indices, quaternion], axis=1)
                shift = np.concatenate([mean, np.zeros(shape.baseline_len)])
                scale = np.concatenate([std, np.ones(shape.baseline_len)])
            self.register_buffer("local", torch.as_tensor(indices, dtype=torch.int64))
            self.register_buffer("local_shift", torch.as_tensor(shift, dtype=torch.float32))
            self.register_buffer("local_scale", torch.as_tensor(scale, dtype=torch.float32))
            self.register_buffer("unit_code", torch.eye(shape.local_units))
            size = self.local.shape[1] + shape.local_units
        if shape.architecture in ("mlp", "local"):
            stack: list[nn.Module] = []
            for _ in range(shape.layers):
                stack += [nn.Linear(size, shape.width), nn.ReLU()]
                size = shape.width
            self.trunk = nn.Sequential(*stack)
            for module in self.trunk:
                if isinstance(module, nn.Linear):
                    nn.init.xavier_normal_(module.weight)
                    nn.init.zeros_(module.bias)
        else:
            self.cells = nn.ModuleList()
            for _ in range(shape.layers):
                self.cells.append(GruCell(size, shape.width))
                size = shape.width
        per_unit = shape.architecture == "local"
        self.head = nn.Linear(shape.width, shape.outputs // shape.local_units if per_unit else shape.outputs)
        if shape.residual:
            # A zero correction: the untrained network is the baseline.
            nn.init.zeros_(self.head.weight)
        else:
            nn.init.xavier_normal_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        if shape.gated:
            self.gate = nn.Linear(shape.width, 1 if per_unit else shape.joints)
            nn.init.zeros_(self.gate.weight)
            nn.init.constant_(self.gate.bias, gate_bias)

    def _input(self, features: torch.Tensor, baseline: torch.Tensor | None) -> torch.Tensor:
        x = (features - self.mean) / self.std
        if self.shape.baseline_input:
            x = torch.cat([x, baseline], dim=-1)
        return x

    def _heads(self, hidden: torch.Tensor):
        return self.head(hidden), (self.gate(hidden) if self.shape.gated else None)

    def forward(self, features: torch.Tensor, baseline: torch.Tensor | None = None):
        """MLP or local: (main output, gate logits or None) for a batch of windows."""
        if self.shape.architecture == "gru":
            raise TypeError("a recurrent network runs through step() or sequence()")
        if self.shape.architecture == "local":
            return self._local(features, baseline)
        return self._heads(self.trunk(self._input(features, baseline)))

    def _local(self, features: torch.Tensor, baseline: torch.Tensor | None):
        """Every unit through the shared trunk: ``[batch, units, own inputs]`` → main
        ``[batch, units × outputs per unit]`` (unit-major, the spec's order) and gate
        ``[batch, joints]``."""
        # Laid out for the exported graph: one Gather with a flat index, and the trunk as
        # plain 2-D products over (batch × units) rows, which tract runs on its matrix
        # kernels (a 2-D-indexed GatherND and batched 3-D products ran ~5× slower). The
        # baseline is gathered with the window (one first product over a unit's inputs:
        # tract splits a product over a concatenation of two gathers into two).
        units, own = self.local.shape
        x = torch.cat([features, baseline], dim=-1) if self.shape.baseline_input else features
        x = (x - self.local_shift) / self.local_scale
        rows = torch.index_select(x, 1, self.local.flatten()).reshape(-1, units, own)
        rows = torch.cat([rows, self.unit_code.expand(x.shape[0], -1, -1)], dim=-1)
        rows = rows.reshape(-1, self.trunk[0].in_features)
        main, gate = self._heads(self.trunk(rows))
        main = main.reshape(-1, units * main.shape[-1])
        return main, (None if gate is None else gate.reshape(-1, units))

    def step(self, features: torch.Tensor, baseline: torch.Tensor | None, state: torch.Tensor):
        """GRU, one frame: (main output, gate logits or None, next state); the state is
        the layers' hidden vectors side by side, ``[batch, layers × width]``."""
        x = self._input(features, baseline)
        W = self.shape.width
        layers = []
        for k, cell in enumerate(self.cells):
            x = cell(cell.input(x), state[..., k * W : (k + 1) * W])
            layers.append(x)
        main, gate = self._heads(x)
        return main, gate, torch.cat(layers, dim=-1)

    def sequence(self, features, baseline, state=None, starts=None):
        """GRU over ``[batch, time, …]``: the outputs at every step and the last state.
        ``starts`` ``[batch, time]`` (bool) zeroes the state before the steps it marks: a
        new run begins there, as the estimator restarts after a gap."""
        batch, steps = features.shape[:2]
        W = self.shape.width
        if state is None:
            state = features.new_zeros(batch, self.shape.state_len)
        x = self._input(features, baseline)
        first = self.cells[0].input(x)  # one matrix product for the whole chunk
        hidden = list(state.split(W, dim=-1))
        tops = []
        for t in range(steps):
            if starts is not None:
                keep = (~starts[:, t]).to(features.dtype)[:, None]
                hidden = [h * keep for h in hidden]
            y = first[:, t]
            for k, cell in enumerate(self.cells):
                y = cell(y if k == 0 else cell.input(y), hidden[k])
                hidden[k] = y
            tops.append(y)
        top = torch.stack(tops, dim=1)
        main, gate = self._heads(top)
        return main, gate, torch.cat(hidden, dim=-1)


# Rotation algebra on [..., 4] quaternions [w, x, y, z] (Hamilton) and [..., 3] vectors.


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def exp_map(r: torch.Tensor) -> torch.Tensor:
    """The rotation of rotation vector ``r`` (rad): angle ‖r‖ about r/‖r‖; exact identity
    and finite gradients at 0."""
    angle2 = (r * r).sum(-1, keepdim=True)
    small = angle2 < 1e-8
    angle = torch.sqrt(torch.where(small, torch.ones_like(angle2), angle2))
    half = 0.5 * angle
    w = torch.where(small, 1 - angle2 / 8, torch.cos(half))
    k = torch.where(small, 0.5 - angle2 / 48, torch.sin(half) / angle)
    return torch.cat([w, k * r], dim=-1)


def compose(baseline: torch.Tensor, residual: torch.Tensor, gate: torch.Tensor | None = None) -> torch.Tensor:
    """``q_baseline · exp(g · r)`` per joint: baseline ``[..., 4J]``, residual ``[..., 3J]``,
    gate logits ``[..., J]`` (g = σ(logit); 1 without a gate) → ``[..., J, 4]``."""
    q = baseline.unflatten(-1, (-1, 4))
    r = residual.unflatten(-1, (-1, 3))
    if gate is not None:
        r = torch.sigmoid(gate)[..., None] * r
    return quat_mul(q, exp_map(r))


def euler_to_quat(zyx: torch.Tensor) -> torch.Tensor:
    """Intrinsic Z-Y′-X″ ``[..., 3]`` (rad, docs/conventions.md) → ``[..., 4]``."""
    half = 0.5 * zyx
    c, s = torch.cos(half), torch.sin(half)
    zero = torch.zeros_like(c[..., 0])
    qz = torch.stack([c[..., 0], zero, zero, s[..., 0]], -1)
    qy = torch.stack([c[..., 1], zero, s[..., 1], zero], -1)
    qx = torch.stack([c[..., 2], s[..., 2], zero, zero], -1)
    return quat_mul(quat_mul(qz, qy), qx)


def quat_to_euler(q: torch.Tensor) -> torch.Tensor:
    """``[..., 4]`` → intrinsic Z-Y′-X″ ``[..., 3]`` rad, as nalgebra's ``euler_angles``
    (``mocap_infer::euler_zyx``) gives them away from gimbal lock."""
    w, x, y, z = q.unbind(-1)
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = torch.asin(torch.clamp(2 * (w * y - x * z), -1 + 1e-7, 1 - 1e-7))
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return torch.stack([yaw, pitch, roll], -1)


def geodesic(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The angle (rad) between unit quaternions ``[..., 4]``, in [0, π]: 2 atan2(‖q − s t‖,
    ‖q + s t‖) with s the sign of their dot product (stable near 0 and π)."""
    sign = torch.where((q * target).sum(-1, keepdim=True) < 0, -1.0, 1.0)
    t = sign * target
    near = torch.sqrt(((q - t) ** 2).sum(-1) + 1e-12)
    far = torch.sqrt(((q + t) ** 2).sum(-1) + 1e-12)
    return 2 * torch.atan2(near, far)


def wrap_angle(difference: torch.Tensor) -> torch.Tensor:
    """Angle differences wrapped to (−π, π], as docs/conventions.md wants errors wrapped."""
    return torch.atan2(torch.sin(difference), torch.cos(difference))


def wrapped_mae(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4 with each angle error wrapped, so ±π is no error (the gradient is 1 almost
    everywhere, as for the plain MAE)."""
    return wrap_angle(predicted - target).abs().mean()


def euler_error(predicted: torch.Tensor, target: torch.Tensor, loss: str) -> torch.Tensor:
    """Per sample, the mean absolute (``euler``) or squared (``euler_mse``) wrapped angle
    error over the last axis."""
    error = wrap_angle(predicted - target)
    return (error.abs() if loss == "euler" else error * error).mean(-1)


def answer(main: torch.Tensor, gate: torch.Tensor | None, baseline: torch.Tensor | None, form: str) -> torch.Tensor:
    """The network's final answer as Euler ``[z, y, x]`` per output (what is scored):
    the output itself (absolute, hybrid), or the composed joint rotations."""
    if form == "absolute":
        return main
    return quat_to_euler(compose(baseline, main, gate)).flatten(-2)


def per_sample_loss(main, gate, baseline, target, *, form: str, loss: str, shrinkage: float = 0.0) -> torch.Tensor:
    """The training loss of each sample ``[...]``: Eq. 4's wrapped MAE over its Euler angles
    (``euler``), their mean squared wrapped error (``euler_mse``: what the report's RMSE
    squares, so a large error weighs more than in Eq. 4) or the mean geodesic angle over its
    rotations (``geodesic``), of the final answer; plus, for residual forms, ``shrinkage`` ×
    the mean correction angle."""
    if form == "absolute":
        if loss in ("euler", "euler_mse"):
            value = euler_error(main, target, loss)
        else:
            q = euler_to_quat(main.unflatten(-1, (-1, 3)))
            value = geodesic(q, euler_to_quat(target.unflatten(-1, (-1, 3)))).mean(-1)
        return value
    q = compose(baseline, main, gate)
    if loss in ("euler", "euler_mse"):
        value = euler_error(quat_to_euler(q).flatten(-2), target, loss)
    else:
        value = geodesic(q, euler_to_quat(target.unflatten(-1, (-1, 3)))).mean(-1)
    if shrinkage > 0:
        r = main.unflatten(-1, (-1, 3))
        if gate is not None:
            r = torch.sigmoid(gate)[..., None] * r
        value = value + shrinkage * torch.sqrt((r * r).sum(-1) + 1e-12).mean(-1)
    return value


def angle_metrics(predicted: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """Wrapped Euler-angle errors over every output angle, in degrees."""
    error = np.degrees(np.arctan2(np.sin(predicted - target), np.cos(predicted - target)))
    return {
        "mae_deg": float(np.abs(error).mean()) if error.size else math.nan,
        "rmse_deg": float(np.sqrt((error**2).mean())) if error.size else math.nan,
        "samples": int(len(error)),
    }


def baseline_euler(baseline: np.ndarray) -> np.ndarray:
    """The baseline's joint rotations ``[n, 4J]`` as Euler ``[n, 3J]`` (rad)."""
    with torch.no_grad():
        q = torch.from_numpy(np.asarray(baseline, np.float64)).unflatten(-1, (-1, 4))
        return quat_to_euler(q).flatten(-2).numpy()
