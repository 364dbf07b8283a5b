"""CLI commands of the few-shot model: `train`, `evaluate prediction`, `bench affordance`."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction


def register(groups: Subparsers, bench_cmds: Subparsers, formatter: type) -> Subparsers:
    """Add the model commands; returns the `evaluate` sub-command group for other modules."""
    from pushbot.model_catalogue import REFERENCE_NAMES, TRAINABLE_SUMMARIES

    train = groups.add_parser(
        "train",
        help="train a few-shot model on a SimPush dataset",
        formatter_class=formatter,
        description="Train one registered model (Adagrad, lr 1e-3 with exponential decay). "
        "A checkpoint is written after every epoch; curves go to CKPT.curves.csv/.png. "
        "Run under torchrun for DistributedDataParallel.\n\nmodels: "
        + "; ".join(f"{k}: {v}" for k, v in TRAINABLE_SUMMARIES.items()),
        epilog="examples:\n  pushbot train --data data/simpush --model anp --epochs 20 "
        "--out runs/anp.pt\n  torchrun --nproc-per-node 2 -m pushbot.cli train --data "
        "data/simpush --model anp --out runs/anp.pt",
    )
    train.add_argument("--data", type=Path, nargs="+", required=True,
                       help="dataset directory (several: their shards are pooled)")  # fmt: skip
    train.add_argument("--model", required=True, choices=sorted(TRAINABLE_SUMMARIES))
    train.add_argument("--out", type=Path, required=True, help="checkpoint file to write")
    train.add_argument("--epochs", type=int, default=20)
    train.add_argument("--batch-size", type=int, help="tuples per step (default: paper's)")
    train.add_argument("--lr", type=float, default=1e-3)
    train.add_argument("--lr-decay", type=float, default=0.95, help="lr factor per epoch")
    train.add_argument("--tuples-per-config", type=int, default=50)
    train.add_argument("--crop-px", type=int, default=40, help="crop resolution (0.3 m side)")
    train.add_argument("--backbone", choices=("small", "resnet50"), default="small")
    train.add_argument("--resnet50-weights", type=Path,
                       help="local torchvision ResNet50 state dict to initialise the CNN from "
                       "(needs --backbone resnet50)")  # fmt: skip
    train.add_argument("--max-minutes", type=float, help="stop after this much training time")
    train.add_argument("--max-steps", type=int, help="at most this many steps per epoch")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--resume", action="store_true", help="continue from --out")
    train.add_argument("--device", help="cpu, cuda, cuda:1 (default: cuda when present)")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(run=_train)

    evaluate = groups.add_parser("evaluate", help="accuracy evaluations", formatter_class=formatter)
    eval_cmds = evaluate.add_subparsers(dest="command", required=True, metavar="COMMAND")
    pred = eval_cmds.add_parser(
        "prediction",
        help="Table 3: prediction errors of models on the same tuples",
        formatter_class=formatter,
        description="Translation (mm) and rotation (deg) errors over the 5th-95th percentile, "
        "the dataset's mean |translation| and |rotation|, and the fraction of errors within "
        "1 and 2 predicted std. Without --checkpoints, the shipped checkpoint. Shapes from "
        "--polygon files count as test shapes.",
        epilog="example:\n  pushbot evaluate prediction --data data/simpush --models "
        "knn,prior_mean --split test --json report.json --markdown report.md",
    )
    pred.add_argument("--data", type=Path, required=True)
    pred.add_argument("--checkpoints", type=Path, nargs="+", help="checkpoint files")
    pred.add_argument("--models", default="knn,prior_mean",
                      help=f"reference models, comma-separated ({', '.join(REFERENCE_NAMES)}); "
                      "'none' for none")  # fmt: skip
    pred.add_argument("--split", choices=("train", "test", "all"), default="test")
    pred.add_argument("--tuples-per-config", type=int, default=50)
    pred.add_argument("--seed", type=int, default=0)
    pred.add_argument("--json", type=Path, help="write the report as JSON here")
    pred.add_argument("--markdown", type=Path, help="write the table as Markdown here")
    pred.add_argument("--no-progress", action="store_true")
    pred.set_defaults(run=_evaluate_prediction)

    aff = bench_cmds.add_parser(
        "affordance",
        help="time one push-affordance map (500 actions from 12 priors)",
        formatter_class=formatter,
        epilog="example:\n  pushbot bench affordance --json",
    )
    aff.add_argument("--checkpoint", type=Path, help="default: the shipped checkpoint")
    aff.add_argument("--repeats", type=int, default=20)
    aff.add_argument("--json", action="store_true")
    aff.set_defaults(run=_bench_affordance)
    return eval_cmds


def _positive(value: int | float | None, flag: str) -> None:
    if value is not None and value <= 0:
        raise InvalidInputError(f"{flag} must be positive, got {value}")


def _train(args: argparse.Namespace) -> int:
    from pushbot.training import TrainConfig, train

    for flag in ("epochs", "batch_size", "lr", "tuples_per_config", "max_minutes", "max_steps"):
        _positive(getattr(args, flag), "--" + flag.replace("_", "-"))
    if not 0 < args.lr_decay <= 1:
        raise InvalidInputError(f"--lr-decay must be in (0, 1], got {args.lr_decay}")
    if args.resume and not args.out.is_file():
        raise InvalidInputError(f"--resume: {args.out} does not exist")
    summary = train(
        TrainConfig(
            data=args.data, model=args.model, out=args.out, epochs=args.epochs,
            batch_size=args.batch_size, lr=args.lr, lr_decay=args.lr_decay,
            tuples_per_config=args.tuples_per_config, crop_px=args.crop_px,
            backbone=args.backbone, resnet50_weights=args.resnet50_weights,
            max_minutes=args.max_minutes, max_steps=args.max_steps, seed=args.seed,
            resume=args.resume, progress=not args.no_progress, device=args.device,
        )
    )  # fmt: skip
    if int(os.environ.get("RANK", "0")) == 0:
        h = summary["history"]
        nan = float("nan")
        print(f"{summary['out']}: {summary['model']}, {summary['epochs_done']} epochs, "
              f"{summary['seconds']:.0f} s; validation {h.get('val_translation_mm', nan):.2f}"
              f" mm, {h.get('val_rotation_deg', nan):.2f} deg")  # fmt: skip
    return 0


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _evaluate_prediction(args: argparse.Namespace) -> int:
    from pushbot.evaluate_prediction import evaluate_prediction, markdown_table

    refs = [] if args.models.strip() == "none" else [m for m in args.models.split(",") if m]
    _positive(args.tuples_per_config, "--tuples-per-config")
    report = evaluate_prediction(
        args.data, args.checkpoints or [None], refs, args.split, args.tuples_per_config,
        args.seed, progress=not args.no_progress,
    )  # fmt: skip
    table = markdown_table(report)
    if args.json:
        _write_text(args.json, json.dumps(report, indent=2) + "\n")
    if args.markdown:
        _write_text(args.markdown, table)
    print(table, end="")
    return 0


def _bench_affordance(args: argparse.Namespace) -> int:
    from pushbot.bench_affordance import run_bench

    _positive(args.repeats, "--repeats")
    result = run_bench(args.checkpoint, repeats=args.repeats)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"model {result['model']}, {result['actions']} actions from {result['priors']} priors")
    print(f"one map (batched)    {result['ms_per_map']:.1f} ms (target {result['target_ms']:.0f})")
    print(f"one at a time        {result['ms_per_map_one_at_a_time']:.0f} ms "
          f"({result['speedup_batched']:.1f}x slower)")  # fmt: skip
    return 0
