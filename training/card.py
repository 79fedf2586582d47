"""The model card written beside each exported model (``models/NAME.md``)."""

from __future__ import annotations

from pathlib import Path


def _metrics_rows(metrics: dict[str, dict]) -> list[str]:
    rows = ["| split | samples | MAE (°) | RMSE (°) |", "|---|---|---|---|"]
    for split, values in metrics.items():
        if values.get("samples"):
            rows.append(
                f"| {split} | {values['samples']} | {values['mae_deg']:.2f} | {values['rmse_deg']:.2f} |"
            )
        else:
            rows.append(f"| {split} | 0 | — | — |")
    return rows


def write_model_card(path: str | Path, *, name: str, summary: dict) -> Path:
    """Writes the card from a training summary (what :mod:`training.train` collects)."""
    path = Path(path)
    kind = summary["output_kind"]
    meaning = (
        "each IMU's displacement from its calibration value (paper, method 1: the hybrid; "
        "the estimator turns each calibration value by it and plugs the result into Eq. 2)"
        if kind == "displacement"
        else "the 12 joint rotations q_parent_child directly (paper, method 2: end-to-end)"
    )
    config = summary["config"]
    trials = summary["trials"]
    lines = [
        f"# {name}",
        "",
        f"An MLP that predicts {meaning}, as Euler angles intrinsic Z-Y'-X'' [z, y, x] in radians.",
        "",
        "## Retrain",
        "",
        "```",
        summary["command"],
        "```",
        "",
        "## Input",
        "",
        f"- feature spec hash `{summary['spec_hash']}` (version {summary['spec_version']}, "
        f"skeleton `{summary['skeleton']}`)",
        f"- {summary['imus_per_segment']} IMU(s) per segment, IR {'on' if summary['ir'] else 'off'}, "
        f"orientation feature `{summary['orientation']}`",
        f"- window {summary['window']} frames × {summary['channels_per_frame']} channels = "
        f"{summary['input_len']} inputs; normalisation (training-split mean/std) is inside the graph",
        "",
        "## Data",
        "",
        f"- dataset `{summary['data']}`, manifest hash `{summary['manifest_hash']}`",
        "- split by trial, never by frame: "
        + ", ".join(f"{split} {count} trials" for split, count in trials.items()),
        "",
        "## Network and training",
        "",
        f"- {config['layers']} dense layers × {config['width']} units, ReLU, Xavier-normal init",
        f"- Adam (lr {config['learning_rate']}), batch {config['batch_size']}, wrapped MAE (Eq. 4)"
        + (f"; AdamW weight decay {config['weight_decay']}" if config.get("weight_decay") else "")
        + (f"; input noise {config['input_noise']} channel std" if config.get("input_noise") else ""),
        f"- early stopping on validation MAE, patience {config['patience']}: best epoch "
        f"{summary['best_epoch']} of {summary['epochs_run']} run"
        + (" (interrupted by the user)" if summary["interrupted"] else ""),
        f"- seed {config['seed']}",
        "",
        "## Metrics (wrapped Euler-angle error over every output angle)",
        "",
        *_metrics_rows(summary["metrics"]),
        "",
    ]
    if kind == "displacement":
        lines += [
            "These are errors of the predicted displacements, not of joint angles; the joint-angle",
            "figures of the hybrid come from `mocapd eval --estimator hybrid`.",
            "",
        ]
    path.write_text("\n".join(lines))
    return path
