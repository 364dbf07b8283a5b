"""`pushbot train`: fit a registered model on SimPush data."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import Formatter, Subparsers, check_positive, output_file_in_run


def register(groups: Subparsers) -> None:
    from pushbot.model.catalogue import TRAINABLE_SUMMARIES

    train = groups.add_parser(
        "train",
        help="train a few-shot model on a SimPush dataset",
        formatter_class=Formatter,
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
    train.add_argument("--out", type=output_file_in_run, required=True,
                       help="checkpoint file to write")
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
    train.add_argument(
        "--init-from",
        type=Path,
        help="start from the weights of this checkpoint that fit the model (e.g. "
        "an anp's into a hybrid; its representation and normalisation are kept)",
    )
    train.add_argument("--device", help="cpu, cuda, cuda:1 (default: cuda when present)")
    train.add_argument("--no-progress", action="store_true")
    train.set_defaults(run=_train)


def _train(args: argparse.Namespace) -> int:
    from pushbot.model.training import TrainConfig, train

    for flag in ("epochs", "batch_size", "lr", "tuples_per_config", "max_minutes", "max_steps"):
        check_positive(getattr(args, flag), "--" + flag.replace("_", "-"))
    if not 0 < args.lr_decay <= 1:
        raise InvalidInputError(f"--lr-decay must be in (0, 1], got {args.lr_decay}")
    if args.resume and not args.out.is_file():
        raise InvalidInputError(f"--resume: {args.out} does not exist")
    if args.resume and args.init_from is not None:
        raise InvalidInputError("--resume and --init-from exclude each other")
    summary = train(
        TrainConfig(
            data=args.data, model=args.model, out=args.out, epochs=args.epochs,
            batch_size=args.batch_size, lr=args.lr, lr_decay=args.lr_decay,
            tuples_per_config=args.tuples_per_config, crop_px=args.crop_px,
            backbone=args.backbone, resnet50_weights=args.resnet50_weights,
            max_minutes=args.max_minutes, max_steps=args.max_steps, seed=args.seed,
            resume=args.resume, progress=not args.no_progress, device=args.device,
            init_from=args.init_from,
        )
    )  # fmt: skip
    if int(os.environ.get("RANK", "0")) == 0:
        h = summary["history"]
        nan = float("nan")
        t, r = h.get("val_translation_mm", nan), h.get("val_rotation_deg", nan)
        validation = (f"validation {t:.2f} mm, {r:.2f} deg" if math.isfinite(t) else
                      "no validation (no configuration held out: too few shards)")  # fmt: skip
        print(f"{summary['out']}: {summary['model']}, {summary['epochs_done']} epochs, "
              f"{summary['seconds']:.0f} s; {validation}")  # fmt: skip
    return 0
