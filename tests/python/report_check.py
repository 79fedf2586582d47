"""Independent check of `mocapd report`'s numbers from its dump.

    .venv/bin/python tests/python/report_check.py DUMP_DIR REPORT_MD

Reads the per-frame outputs and truth that the report scored (DUMP_DIR/frames/*/*.csv:
quaternions [w, x, y, z] of estimate and truth per frame and joint) and recomputes, with
numpy and nothing from mocapd: the Euler angles (intrinsic Z-Y'-X''), the wrapped
errors, RMSE and MAE per run and split (Table I and the preset rows), the per-joint mean
and population standard deviation of the absolute error (Fig. 7), each trial's spectral
speed (Fig. 9's x axis: unwrap, detrend, Hann window, rfft, power-weighted mean
frequency without DC), Fig. 9's bins and their RMSE, and the MAE reduction. Each must
equal DUMP_DIR/figures.json to 1e-6, and report.md must show the Table I, MAE and
reduction figures as rounded from them. Exits non-zero on the first mismatch.
"""

from __future__ import annotations

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

TOL = 1e-6
FRAME_RATE_HZ = 30.0
SPEED_BINS = 5


def euler_zyx_deg(q: np.ndarray) -> np.ndarray:
    """[z, y, x] degrees of unit quaternions [w, x, y, z] (rows)."""
    w, x, y, z = q.T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return np.degrees(np.stack([yaw, pitch, roll], axis=1))


def wrap(d: np.ndarray) -> np.ndarray:
    return (d + 180.0) % 360.0 - 180.0


class Frames:
    """Every dumped row, as arrays."""

    def __init__(self, dump: Path):
        cols = defaultdict(list)
        files = sorted((dump / "frames").glob("*/*.csv"))
        if not files:
            raise SystemExit(f"no dump files under {dump / 'frames'}")
        for path in files:
            with path.open() as f:
                for row in csv.DictReader(f):
                    for key, value in row.items():
                        cols[key].append(value)
        self.key = np.array(
            [f"{b}|{e}|{m}" for b, e, m in zip(cols["benchmark"], cols["estimator"], cols["model"])]
        )
        self.split = np.array(cols["split"])
        self.trial = np.array(cols["trial_id"])
        self.time = np.array([int(t) for t in cols["time_ns"]])
        self.joint = np.array(cols["joint"])
        est = np.array([[float(v) if v else np.nan for v in r] for r in zip(*(cols[f"est_{c}"] for c in "wxyz"))])
        true = np.array([[float(v) for v in r] for r in zip(*(cols[f"true_{c}"] for c in "wxyz"))])
        self.valid = ~np.isnan(est[:, 0])
        self.true_euler = euler_zyx_deg(true)
        self.error = np.full((len(est), 3), np.nan)
        self.error[self.valid] = wrap(euler_zyx_deg(est[self.valid]) - self.true_euler[self.valid])
        print(f"read {len(est)} joint-frames from {len(files)} dump files")

    def errors(self, mask: np.ndarray) -> np.ndarray:
        return self.error[mask & self.valid]


def run_key(run: dict) -> str:
    return f"{run['benchmark']}|{run['estimator']}|{run['model']}"


WORST = [0.0]


def close(what: str, ours: float | None, theirs: float | None) -> None:
    if ours is None or theirs is None:
        if ours is not theirs:
            raise SystemExit(f"{what}: python {ours} vs report {theirs}")
        return
    if not abs(ours - theirs) <= TOL:
        raise SystemExit(f"{what}: python {ours!r} vs report {theirs!r} (|Δ| = {abs(ours - theirs):.3g})")
    WORST[0] = max(WORST[0], abs(ours - theirs))


def rmse_mae(e: np.ndarray) -> tuple[float | None, float | None]:
    if e.size == 0:
        return None, None
    return float(np.sqrt(np.mean(e * e))), float(np.mean(np.abs(e)))


def spectral_speed(profiles: list[np.ndarray]) -> tuple[float, float] | None:
    n = len(profiles[0])
    if n < 16:
        return None
    window = np.hanning(n)
    power = np.zeros(n // 2 + 1)
    for p in profiles:
        a = np.unwrap(p, period=360.0)
        power += np.abs(np.fft.rfft((a - a.mean()) * window)) ** 2
    power[0] = 0.0
    freq = np.arange(len(power)) * FRAME_RATE_HZ / n
    if power.sum() <= 0:
        return None
    return float((freq * power).sum() / power.sum()), float(freq[1 + np.argmax(power[1:])])


def main() -> int:
    dump, report_md = Path(sys.argv[1]), Path(sys.argv[2])
    figures = json.loads((dump / "figures.json").read_text())
    report = report_md.read_text()
    frames = Frames(dump)
    checked = 0

    # Table I and every preset row.
    for row in figures["rows"]:
        for cell in row["cells"]:
            if "not_run" in cell:
                continue
            for split in ("seen", "unseen"):
                e = frames.errors((frames.key == run_key(cell)) & (frames.split == split))
                rmse, mae = rmse_mae(e)
                close(f"{row['label']} {cell['estimator']} {split} RMSE", rmse, cell[split]["rmse_deg"])
                close(f"{row['label']} {cell['estimator']} {split} MAE", mae, cell[split]["mae_deg"])
                if len(e) != cell[split]["joint_frames"]:
                    raise SystemExit(f"{row['label']} {cell['estimator']} {split}: {len(e)} joint-frames")
                if rmse is not None and f"{rmse:.2f}°" not in report:
                    raise SystemExit(f"report.md does not show {rmse:.2f}°")
                checked += 2

    # Every category and held-out CMU performer and clip of every row, pooled over its trials.
    for group in figures["groups"]:
        in_group = np.isin(frames.trial, group["trials"])
        for run in group["runs"]:
            rmse, _ = rmse_mae(frames.errors((frames.key == run_key(run)) & in_group))
            close(f"{group['row']} {group['group']} {run['estimator']} RMSE", rmse, run["rmse_deg"])
            if rmse is not None and f"{rmse:.2f}°" not in report:
                raise SystemExit(f"report.md does not show {rmse:.2f}° ({group['row']} {group['group']})")
            checked += 1

    # The MAE reduction against the baseline, as report.md prints it.
    table1 = figures["table1"]
    for split in ("seen", "unseen"):
        base = table1[0].get(split, {}).get("mae_deg")
        for cell in table1[1:]:
            if "not_run" in cell or not base:
                continue
            reduction = 100.0 * (base - cell[split]["mae_deg"]) / base
            if f"{reduction:.1f} %" not in report:
                raise SystemExit(f"report.md does not show the {split} {cell['estimator']} reduction {reduction:.1f} %")
            checked += 1

    # Fig. 7: per-joint mean and spread of |error|.
    for split, per_estimator in figures["fig7"].items():
        for estimator, entry in per_estimator.items():
            mask = (frames.key == run_key(entry["run"])) & (frames.split == split)
            for joint in entry["joints"]:
                e = np.abs(frames.errors(mask & (frames.joint == joint["joint"]))).ravel()
                mean = float(e.mean()) if e.size else None
                std = float(e.std()) if e.size else None
                close(f"fig7 {split} {estimator} {joint['joint']} mean", mean, joint["mean_deg"])
                close(f"fig7 {split} {estimator} {joint['joint']} std", std, joint["std_deg"])
                if e.size != joint["samples"]:
                    raise SystemExit(f"fig7 {joint['joint']}: {e.size} samples vs {joint['samples']}")
                checked += 2

    # Each trial's speed, from the truth the baseline run was scored against.
    speeds = {}
    for trial in figures["trials"]:
        base = f"{trial['benchmark']}|baseline|none"
        mask = (frames.key == base) & (frames.trial == trial["trial_id"])
        times = np.unique(frames.time[mask])
        if len(times) != trial["frames"]:
            raise SystemExit(f"{trial['trial_id']}: {len(times)} frames vs {trial['frames']}")
        joints = list(dict.fromkeys(frames.joint[mask]))
        profiles = []
        for joint in joints:
            m = mask & (frames.joint == joint)
            order = np.argsort(frames.time[m], kind="stable")
            angles = frames.true_euler[m][order]
            profiles.extend(angles[:, axis] for axis in range(3))
        speed = spectral_speed(profiles)
        close(f"{trial['trial_id']} mean speed", speed and speed[0], trial["mean_hz"])
        close(f"{trial['trial_id']} dominant speed", speed and speed[1], trial["dominant_hz"])
        if trial["benchmark"] == figures["trials"][0]["benchmark"] and speed:
            speeds.setdefault(trial["split"], []).append((speed[0], trial["trial_id"]))
        checked += 2

    # Fig. 9: the bins, and each estimator's RMSE over a bin's trials.
    runs = {c["estimator"]: c for c in table1 if "not_run" not in c}
    for split, bins in figures["fig9"].items():
        ranked = sorted(speeds.get(split, []))
        n, b_count = len(ranked), min(SPEED_BINS, len(ranked))
        if len(bins) != b_count:
            raise SystemExit(f"fig9 {split}: {len(bins)} bins, expected {b_count}")
        for b, entry in enumerate(bins):
            members = ranked[b * n // b_count:(b + 1) * n // b_count]
            if [t for _, t in members] != entry["trials"]:
                raise SystemExit(f"fig9 {split} bin {b}: {entry['trials']} vs {members}")
            close(f"fig9 {split} bin {b} speed", float(np.mean([s for s, _ in members])), entry["mean_speed_hz"])
            for estimator, cell in runs.items():
                mask = (frames.key == run_key(cell)) & (frames.split == split) & np.isin(frames.trial, entry["trials"])
                close(f"fig9 {split} bin {b} {estimator}", rmse_mae(frames.errors(mask))[0], entry["rmse_deg"][estimator])
                checked += 1

    print(f"checked {checked} figures against numpy: all within {TOL} (largest |Δ| {WORST[0]:.2g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
