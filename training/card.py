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


FORM_MEANING = {
    "residual": (
        "a rotation vector r_j per joint that corrects the baseline (Eq. 2 with the "
        "calibration, which the estimator computes beside the network): "
        "q_j = q_baseline_j · exp(r_j); untrained, it is the baseline"
    ),
    "gated": (
        "a rotation vector r_j and a confidence logit c_j per joint that correct the baseline "
        "(Eq. 2 with the calibration, which the estimator computes beside the network): "
        "q_j = q_baseline_j · exp(σ(c_j) · r_j), output `gate` holding c"
    ),
}


def _meaning(kind: str, form: str) -> str:
    if kind == "displacement":
        return (
            "each IMU's displacement from its calibration value (paper, method 1: the hybrid; "
            "the estimator turns each calibration value by it and plugs the result into Eq. 2), "
            "as Euler angles intrinsic Z-Y'-X'' [z, y, x] in radians"
        )
    if form in FORM_MEANING:
        return FORM_MEANING[form] + "; scored as the composed rotation, in Euler angles"
    return (
        "the 12 joint rotations q_parent_child directly (paper, method 2: end-to-end), as Euler "
        "angles intrinsic Z-Y'-X'' [z, y, x] in radians"
    )


def _stopping(config: dict, kind: str) -> str:
    if config.get("validation_score") == "source_ratio":
        reference = "that of no displacement" if kind == "displacement" else "the rotation chain's"
        return ("the validation score: the mean over (garment preset, motion source) groups of "
                f"the group's MAE over {reference}")
    return "validation MAE"


def _network(config: dict) -> str:
    if config.get("architecture", "mlp") == "local":
        return (
            f"- local: one MLP of {config['layers']} dense layers × {config['width']} units "
            f"(ReLU, Xavier-normal init) shared by every unit (each joint of an end-to-end "
            f"network, each segment of a hybrid), reading the unit's two segments' channels over "
            f"the window (a joint's parent and child; a segment and its parent), a one-hot of the unit"
            + (" and the baseline rotation of its joint" if config.get("baseline_input") else "")
        )
    if config.get("architecture", "mlp") == "gru":
        return (
            f"- {config['layers']} stacked GRU cell(s) × {config['width']} units, a linear head; "
            f"the state ({config['layers'] * config['width']} values, input `state`, output "
            f"`state_next`) is carried from frame to frame and zeroed on a new run; truncated "
            f"back-propagation through time over {config['sequence_length']}-frame chunks"
        )
    return f"- {config['layers']} dense layers × {config['width']} units, ReLU, Xavier-normal init"


def _loss(config: dict) -> str:
    if config.get("loss", "euler") == "geodesic":
        text = "geodesic angle between the answer and the true rotation"
    elif config.get("loss") == "euler_mse":
        text = "wrapped mean squared error of the Euler angles (the report's RMSE, squared)"
    else:
        text = "wrapped MAE (Eq. 4)"
    if config.get("form", "absolute") != "absolute":
        text += " of the composed rotation"
        if config.get("shrinkage"):
            text += f" + {config['shrinkage']} × mean correction angle (shrinkage)"
    return text


def holdout_lines(holdouts: list[dict]) -> list[str]:
    """The card's hold-outs section from :meth:`training.dataset.Dataset.holdouts`."""
    lines = [
        "### Hold-outs (by source, from the manifest)",
        "",
        "| category | subjects | CMU performers | whole CMU takes of training performers | garment families |",
        "|---|---|---|---|---|",
    ]
    for row in holdouts:
        lines.append(
            f"| {row['category']} | {row['subjects'] or '—'} | {', '.join(row['performers']) or '—'} "
            f"| {', '.join(row['takes_of_training_performers']) or '—'} "
            f"| {', '.join(row['garment_families']) or '—'} |"
        )
    return lines + [""]


def _pool_rows(pool: dict[str, list[dict]]) -> list[str]:
    rows = [
        "| split | garment | motion source | trials | frames | mirrored | time-warped |",
        "|---|---|---|---|---|---|---|",
    ]
    for split, entries in pool.items():
        for e in entries:
            rows.append(
                f"| {split} | {e['preset']} | {e['source']} | {e['trials']} | {e['frames']} "
                f"| {e['mirrored']} | {e['warped']} |"
            )
    return rows


def write_model_card(path: str | Path, *, name: str, summary: dict) -> Path:
    """Writes the card from a training summary (what :mod:`training.train` collects)."""
    path = Path(path)
    kind = summary["output_kind"]
    config = summary["config"]
    form = config.get("form", "absolute")
    architecture = {"gru": "a GRU", "local": "a local MLP"}.get(config.get("architecture", "mlp"), "an MLP")
    trials = summary["trials"]
    lines = [
        f"# {name}",
        "",
        f"{architecture[0].upper()}{architecture[1:]} that predicts {_meaning(kind, form)}.",
        "",
        f"- output kind `{kind}`, form `{form}`"
        + ("; the network also reads the baseline's q_parent_child (input `baseline`)"
           if config.get("baseline_input") else ""),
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
        "- no test trial was opened: the test categories are scored by `mocapd report`",
        "",
        *(
            ["### Motion pool", "", *_pool_rows(summary["pool"]), ""]
            if summary.get("pool") else []
        ),
        *(holdout_lines(summary["holdouts"]) if summary.get("holdouts") else []),
        "## Network and training",
        "",
        _network(config),
        f"- Adam (lr {config['learning_rate']}), batch {config['batch_size']}"
        + (" lanes" if config.get("architecture") == "gru" else "")
        + f", {_loss(config)}"
        + (f"; initial gate logit {config['gate_bias']}" if form == "gated" else "")
        + (f"; AdamW weight decay {config['weight_decay']}" if config.get("weight_decay") else "")
        + (f"; input noise {config['input_noise']} channel std" if config.get("input_noise") else ""),
        *(
            ["- loss weighted so that every (garment preset, motion source) group of the training "
             "split counts the same, whatever its frames"]
            if config.get("balance") == "sources" else []
        ),
        f"- early stopping on {_stopping(config, kind)}, patience {config['patience']}: best epoch "
        f"{summary['best_epoch']} of {summary['epochs_run']} run"
        + (" (interrupted by the user)" if summary["interrupted"] else ""),
        f"- seed {config['seed']}",
        "",
        "## Metrics (wrapped Euler-angle error over every output angle)",
        "",
        *_metrics_rows(summary["metrics"]),
        "",
    ]
    if any(split.endswith("(baseline)") for split in summary["metrics"]):
        lines += [
            "Rows marked (baseline) score the rotation chain alone (Eq. 2 with the calibration,",
            "the dataset's `baseline` tensor) on the same samples: the bar a learned model must beat.",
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
