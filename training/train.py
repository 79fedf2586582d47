"""Train one network and export it to ONNX with its model card.

    python -m training.train --data DIR --output hybrid|e2e --out models/NAME.onnx \
        [--layers 4 --width 128 --window 7 --imus 1 --ir on --orientation none ...] \
        [--form absolute|residual|gated --architecture mlp|gru|local --loss euler|euler_mse|geodesic ...]

Only the ``train`` and ``validation`` splits are opened: early stopping and every choice
of the model are made on validation trials (held-out subjects and performers); the test
categories are scored by ``mocapd report`` and never seen here.

Progress shows as a bar per epoch and one line per epoch with the losses. Ctrl-C stops
training cleanly: the best model so far is exported as if training had ended.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import asdict
from pathlib import Path

from .card import write_model_card
from .dataset import Dataset, DatasetError, load_split
from .export import OUTPUT_KIND, export_onnx, output_kind
from .fit import BALANCES, VALIDATION_SCORES, FitConfig, FitResult, evaluate, fit
from .model import ARCHITECTURES, FORMS, LOSSES, angle_metrics, baseline_euler
from .spec import SpecError, select


def train_network(
    data: str | Path,
    output: str,
    config: FitConfig,
    *,
    imus: int | None = None,
    ir: bool | None = None,
    orientation: str | None = None,
    window: int = 7,
) -> tuple[FitResult, dict]:
    """Trains on ``data`` narrowed to the selection; returns the fit and a summary with
    metrics on every split that has samples."""
    dataset = Dataset.open(data)
    spec = select(dataset.spec, imus_per_segment=imus, ir=ir, orientation=orientation, window=window)
    splits = {name: load_split(dataset, name, spec, output) for name in ("train", "validation")}
    categories = dataset.categories("validation")
    if len(categories) > 1:
        for category in categories:
            splits[f"validation:{category}"] = load_split(dataset, "validation", spec, output, category)
    result = fit(splits["train"], splits["validation"], config)
    metrics = {name: evaluate(result.model, split) for name, split in splits.items()}
    if output == "e2e" and dataset.has_baseline:
        # What the rotation chain alone scores on the same samples: the bar to stay under.
        for name, split in splits.items():
            if len(split):
                metrics[f"{name} (baseline)"] = angle_metrics(baseline_euler(split.baselines()), split.outputs())
    summary = {
        "data": str(data),
        "manifest_hash": dataset.hash,
        "output": output,
        "output_kind": output_kind(output, config.form),
        "spec_hash": spec.hash,
        "spec_version": spec.document["version"],
        "skeleton": spec.skeleton,
        "imus_per_segment": spec.imus_per_segment,
        "ir": spec.ir,
        "orientation": spec.orientation,
        "window": spec.window,
        "channels_per_frame": len(spec.channels),
        "input_len": spec.input_len,
        "trials": {name: len(split.trial_ids) for name, split in splits.items()},
        "pool": {name: dataset.pool(name) for name in ("train", "validation")},
        "holdouts": dataset.holdouts(),
        "config": asdict(config),
        "best_epoch": result.best_epoch,
        "epochs_run": result.epochs_run,
        "stopped_early": result.stopped_early,
        "interrupted": result.interrupted,
        "metrics": metrics,
        "spec": spec,
    }
    return result, summary


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m training.train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dataset folder (manifest.json + trials)")
    parser.add_argument("--output", required=True, choices=sorted(OUTPUT_KIND), help="hybrid (displacements) or e2e (joint angles)")
    parser.add_argument("--out", required=True, help="ONNX file to write; the model card goes beside it as .md")
    parser.add_argument("--layers", type=int, default=4, help="hidden dense layers (default 4)")
    parser.add_argument("--width", type=int, default=128, help="units per hidden layer (default 128)")
    parser.add_argument("--window", type=int, default=7, help="context window in frames (default 7)")
    parser.add_argument("--imus", type=int, default=None, help="IMUs per segment to use (default: all in the dataset)")
    parser.add_argument("--ir", choices=("on", "off"), default=None, help="use the IR gap channels (default: as the dataset)")
    parser.add_argument("--orientation", choices=("none", "relative_to_root"), default=None, help="orientation feature (default: as the dataset)")
    parser.add_argument("--epochs", type=int, default=200, help="maximum epochs (default 200)")
    parser.add_argument("--patience", type=int, default=10, help="early-stopping patience in epochs (default 10)")
    parser.add_argument("--batch-size", type=int, default=256, help="samples per step (default 256)")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    parser.add_argument("--weight-decay", type=float, default=0.0, help="AdamW decoupled weight decay (default 0: Adam)")
    parser.add_argument("--input-noise", type=float, default=0.0, help="Gaussian noise on training inputs, in channel standard deviations (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="seed for initialisation and shuffling (default 0)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar or epoch lines")
    parser.add_argument("--architecture", choices=ARCHITECTURES, default="mlp", help="mlp (one window per answer), gru (streams a state) or local (one MLP shared by the joints or segments, each reading its own two segments); default mlp")
    parser.add_argument("--form", choices=FORMS, default="absolute", help="end-to-end: absolute joint rotations (the paper), a residual on the baseline, or a gated residual (default absolute)")
    parser.add_argument("--loss", choices=LOSSES, default="euler", help="wrapped Euler MAE (Eq. 4), wrapped Euler mean squared error, or geodesic angle (default euler)")
    parser.add_argument("--shrinkage", type=float, default=0.0, help="residual forms: λ of λ · mean correction angle added to the loss (default 0)")
    parser.add_argument("--baseline-input", action="store_true", help="the network also reads the baseline's joint rotations")
    parser.add_argument("--sequence-length", type=int, default=64, help="gru: frames per truncated-BPTT chunk (default 64)")
    parser.add_argument("--gate-bias", type=float, default=0.0, help="gated: initial gate logit (default 0, σ = 0.5)")
    parser.add_argument("--balance", choices=BALANCES, default="none", help="sources: every (garment preset, motion source) group of the training split weighs the same in the loss, whatever its frames (default none)")
    parser.add_argument("--validation-score", choices=VALIDATION_SCORES, default="mae", help="what early stopping minimises: the validation MAE, or the mean over its (preset, source) groups of the group's MAE over the rotation chain's (no displacement for the hybrid); default mae")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    command = "python -m training.train " + shlex.join(argv)
    try:
        if args.form != "absolute" and args.output != "e2e":
            raise ValueError(f"--form {args.form} is for end-to-end networks: use --output e2e")
        config = FitConfig(
            layers=args.layers,
            width=args.width,
            epochs=args.epochs,
            patience=args.patience,
            batch_size=args.batch_size,
            learning_rate=args.lr,
            weight_decay=args.weight_decay,
            input_noise=args.input_noise,
            seed=args.seed,
            progress=not args.quiet,
            architecture=args.architecture,
            form=args.form,
            loss=args.loss,
            shrinkage=args.shrinkage,
            baseline_input=args.baseline_input,
            sequence_length=args.sequence_length,
            gate_bias=args.gate_bias,
            balance=args.balance,
            validation_score=args.validation_score,
        )
        result, summary = train_network(
            args.data,
            args.output,
            config,
            imus=args.imus,
            ir=None if args.ir is None else args.ir == "on",
            orientation=args.orientation,
            window=args.window,
        )
    except (DatasetError, SpecError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted before the first epoch finished; nothing written", file=sys.stderr)
        return 130
    summary["command"] = command
    validation = {"validation": summary["metrics"]["validation"], "best_epoch": result.best_epoch}
    out = Path(args.out)
    export_onnx(
        result.model,
        summary["spec"],
        args.output,
        out,
        manifest_hash=summary["manifest_hash"],
        validation=validation,
        command=command,
    )
    card = write_model_card(out.with_suffix(".md"), name=out.stem, summary=summary)
    for split, values in summary["metrics"].items():
        if values["samples"]:
            print(f"{split}: MAE {values['mae_deg']:.2f}°, RMSE {values['rmse_deg']:.2f}° over {values['samples']} samples")
    print(f"wrote {out} and {card}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
