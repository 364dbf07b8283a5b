"""`pushbot train`: fit a registered model on SimPush tuples (paper §5.3 settings by default).

Adagrad with an exponentially decaying learning rate; a checkpoint after every epoch (and when a
time budget ends the run), ``--resume`` continues from one; train/validation curves as CSV and
PNG beside the checkpoint. Under ``torchrun`` it runs DistributedDataParallel: every rank reads
the same tuple stream and takes its slice of each global batch, so N ranks take the same steps as
one process with the same global batch.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from hardware.errors import InvalidInputError
from pushbot.errors import CheckpointError
from pushbot.model.checkpoint import (
    Normalisation,
    atomic_torch_save,
    build_model,
    make_payload,
    read_payload,
)
from pushbot.model.networks import ResNet50Stem, load_resnet50_weights
from pushbot.model.physics_features import physics_tuples
from pushbot.model.registry import TRAINABLE, Batch, Prediction, PushModel
from pushbot.model.representation import RepresentationConfig
from pushbot.model.tuples import (
    PRIORS,
    PushTuple,
    collate,
    read_shard,
    select_shards,
    stream_tuples,
)
from pushbot_base.files import atomic_write
from pushbot_base.progress import progress_bar
from sim_backend.errors import DatasetError

VALIDATION_TUPLES_PER_CONFIG = 10


@dataclass
class TrainConfig:
    data: Path | list[Path]  # one dataset directory or several (their shards are pooled)
    model: str
    out: Path
    epochs: int = 20
    batch_size: int | None = None  # None: the paper's size for the model
    lr: float = 1e-3
    lr_decay: float = 0.95  # per epoch
    tuples_per_config: int = 50
    crop_px: int = 40
    backbone: str = "small"
    resnet50_weights: Path | None = None
    max_minutes: float | None = None
    max_steps: int | None = None  # per epoch; for smoke tests
    seed: int = 0
    resume: bool = False
    progress: bool = True
    device: str | None = None
    init_from: Path | None = None  # a checkpoint whose matching weights start the model

    def resolved_batch_size(self) -> int:
        return self.batch_size or TRAINABLE[self.model].batch_size


def to_torch(arrays: dict[str, np.ndarray], norm: Normalisation, device: torch.device) -> Batch:
    batch = {k: torch.from_numpy(v).to(device) for k, v in arrays.items()}
    for key in ("outcomes", "physics", "physics_rms"):
        if key in batch:
            batch[key] = batch[key] / norm.scale(device)
    return batch


def compute_loss(
    model: PushModel, name: str, batch: Batch, priors: int, half_extent: float
) -> torch.Tensor:
    return prediction_loss(model(batch, priors=priors), name, batch, priors, half_extent)


def prediction_loss(
    prediction: Prediction, name: str, batch: Batch, priors: int, half_extent: float
) -> torch.Tensor:
    """The model's training loss for a prediction already made on ``batch``."""
    mean, std, aux = prediction
    target = batch["outcomes"][:, priors:]
    if TRAINABLE[name].build.loss == "nll":
        assert std is not None
        return (torch.log(std) + 0.5 * ((target - mean) / std) ** 2).mean()
    loss = ((target - mean) ** 2).mean()
    if "com" in aux:
        loss = loss + ((aux["com"] - batch["com"] / half_extent) ** 2).mean()
    return loss


def fit_normalisation(shards: list[tuple[str, int, Path]]) -> Normalisation:
    """RMS translation component and rotation over the training shards (a cheap column scan)."""
    sq_t, sq_r, count = 0.0, 0.0, 0
    for _, _, path in shards:
        cols = read_shard(path)
        sq_t += float(np.sum(cols["dx"] ** 2 + cols["dy"] ** 2)) / 2.0
        sq_r += float(np.sum(cols["dtheta"] ** 2))
        count += len(cols["dx"])
    return Normalisation(
        translation_m=max(math.sqrt(sq_t / count), 1e-4),
        rotation_rad=max(math.sqrt(sq_r / count), 1e-4),
    )


def batches(stream: Iterator[PushTuple], size: int) -> Iterator[list[PushTuple]]:
    """Full batches only, so every rank gets an equal slice."""
    chunk: list[PushTuple] = []
    for item in stream:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []


@torch.no_grad()
def validate(
    model: PushModel,
    name: str,
    shards: list,
    rep: RepresentationConfig,
    norm: Normalisation,
    device: torch.device,
    batch_size: int,
) -> dict[str, float]:
    """Loss and mean errors (mm, degrees) on the held-out configurations."""
    model.eval()
    losses, t_err, r_err = [], [], []
    stream = stream_tuples(shards, rep, seed=12345, tuples_per_config=VALIDATION_TUPLES_PER_CONFIG,
                           make=physics_tuples if model.needs_physics else None)  # fmt: skip
    for chunk in batches(stream, batch_size):
        batch = to_torch(collate(chunk), norm, device)
        prediction = model(batch, priors=PRIORS)
        losses.append(float(prediction_loss(prediction, name, batch, PRIORS, rep.half_extent)))
        mean = prediction[0]
        scale = norm.scale(device)
        err = (mean - batch["outcomes"][:, PRIORS:]) * scale
        t_err.append(torch.linalg.vector_norm(err[..., :2], dim=-1).flatten().cpu())
        r_err.append(err[..., 2].abs().flatten().cpu())
    model.train()
    if not losses:
        return {"val_loss": float("nan"), "val_translation_mm": float("nan"),
                "val_rotation_deg": float("nan")}  # fmt: skip
    return {
        "val_loss": float(np.mean(losses)),
        "val_translation_mm": float(torch.cat(t_err).mean() * 1000.0),
        "val_rotation_deg": float(np.degrees(float(torch.cat(r_err).mean()))),
    }


def write_curves(history: list[dict[str, float]], out: Path) -> tuple[Path, Path]:
    """``<out>.curves.csv`` and ``<out>.curves.png`` (loss and validation errors per epoch)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    csv_path = out.with_suffix(".curves.csv")
    png_path = out.with_suffix(".curves.png")
    keys: list[str] = []
    for row in history:  # rows of older runs may lack newer columns
        keys += [k for k in row if k not in keys]

    def write_csv(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=keys or ["epoch"], restval="")
            writer.writeheader()
            writer.writerows(history)

    atomic_write(csv_path, write_csv)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    epochs = [h["epoch"] for h in history]
    axes[0].plot(epochs, [h["train_loss"] for h in history], "o-", label="train")
    axes[0].plot(epochs, [h["val_loss"] for h in history], "o-", label="validation")
    axes[0].set_title("loss")
    axes[0].legend()
    axes[1].plot(epochs, [h["val_translation_mm"] for h in history], "o-")
    axes[1].set_title("validation translation error (mm)")
    axes[2].plot(epochs, [h["val_rotation_deg"] for h in history], "o-")
    axes[2].set_title("validation rotation error (deg)")
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{out.name}")
    fig.tight_layout()
    try:
        atomic_write(png_path, lambda tmp: fig.savefig(tmp, dpi=100))
    finally:
        plt.close(fig)
    return csv_path, png_path


def _distributed(device: torch.device) -> tuple[int, int]:
    """(rank, world size); joins the torchrun process group (nccl on GPUs, gloo on CPUs)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return (dist.get_rank(), world) if world > 1 else (0, 1)


def best_path(out: Path) -> Path:
    """Where training keeps the checkpoint of its lowest validation loss: `CKPT.best.pt`."""
    out = Path(out)
    return out.with_name(f"{out.stem}.best{out.suffix}")


def _keep_best(history: list[dict[str, float]], out: Path) -> None:
    """Copy the checkpoint just written to `best_path` when its epoch is complete and has the
    lowest validation loss so far (the epoch to ship; later ones may over-fit)."""
    last = history[-1]
    losses = [h["val_loss"] for h in history if h["complete"] and math.isfinite(h["val_loss"])]
    if not (last["complete"] and math.isfinite(last["val_loss"])):
        return
    if last["val_loss"] > min(losses):
        return
    data = Path(out).read_bytes()
    atomic_write(best_path(out), lambda tmp: Path(tmp).write_bytes(data))


def _any(flag: bool, world: int, device: torch.device) -> bool:
    """True on every rank when ``flag`` is true on any (so ranks stop together)."""
    if world == 1:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t)
    return bool(t.item() > 0)


def train(cfg: TrainConfig) -> dict[str, Any]:
    """Train and return a summary (epochs, final validation metrics, paths, seconds)."""
    if cfg.model not in TRAINABLE:
        raise InvalidInputError(f"unknown model {cfg.model!r}; trainable: {', '.join(TRAINABLE)}")
    device = torch.device(cfg.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if device.type == "cuda" and int(os.environ.get("WORLD_SIZE", "1")) > 1:
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    rank, world = _distributed(device)
    batch_size = cfg.resolved_batch_size()
    if batch_size % world:
        raise InvalidInputError(f"batch size {batch_size} is not divisible by {world} ranks")
    local = batch_size // world
    rep = RepresentationConfig(crop_px=cfg.crop_px)
    directories = cfg.data if isinstance(cfg.data, list) else [cfg.data]
    fit_shards = [s for d in directories for s in select_shards(d, "train", "fit")]
    val_shards = []
    for directory in directories:
        try:
            val_shards += select_shards(directory, "train", "validation")
        except DatasetError:  # a tiny dataset may have no held-out configuration
            pass

    torch.manual_seed(cfg.seed)
    payload: dict[str, Any] | None = read_payload(cfg.out) if cfg.resume else None
    if payload is not None:
        if payload["model"] != cfg.model:
            raise CheckpointError(f"{cfg.out}: holds {payload['model']!r}, not {cfg.model!r}")
        rep = RepresentationConfig(**payload["representation"])
        norm = Normalisation(**payload["normalisation"])
        backbone = payload["backbone"]
    elif cfg.init_from is not None:
        start = read_payload(cfg.init_from)
        rep = RepresentationConfig(**start["representation"])
        norm = Normalisation(**start["normalisation"])
        backbone = start["backbone"]
    else:
        norm = fit_normalisation(fit_shards)
        backbone = cfg.backbone
    model = build_model(cfg.model, rep, backbone)
    if payload is None and cfg.init_from is not None:
        _load_matching(model, start["state_dict"], cfg.init_from)
    if payload is None and cfg.resnet50_weights is not None:
        stem = getattr(getattr(model, "encoder", None), "backbone", None)
        if not isinstance(stem, ResNet50Stem):
            raise InvalidInputError("--resnet50-weights needs --backbone resnet50 and a CNN model")
        load_resnet50_weights(stem, cfg.resnet50_weights)
    if payload is not None:
        model.load_state_dict(payload["state_dict"])
    # On the device before the optimizer: Adagrad allocates its state when it is constructed.
    model.to(device).train()
    optimizer = torch.optim.Adagrad(model.parameters(), lr=cfg.lr)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=cfg.lr_decay)
    history: list[dict[str, float]] = []
    start_epoch = 1
    if payload is not None:
        if "optimizer" in payload:
            optimizer.load_state_dict(payload["optimizer"])
            scheduler.load_state_dict(payload["scheduler"])
        history = list(payload.get("history", []))
        start_epoch = int(payload.get("epoch", 0)) + 1
    net: torch.nn.Module = DistributedDataParallel(model) if world > 1 else model
    per_epoch = len(fit_shards) * cfg.tuples_per_config // batch_size
    if cfg.max_steps is not None:
        per_epoch = min(per_epoch, cfg.max_steps)
    started = time.monotonic()
    out_of_time = False
    epoch = done = start_epoch - 1
    for epoch in range(start_epoch, cfg.epochs + 1):
        stream = stream_tuples(fit_shards, rep, seed=cfg.seed * 100_003 + epoch,
                               tuples_per_config=cfg.tuples_per_config,
                               make=physics_tuples if model.needs_physics else None)  # fmt: skip
        bar = progress_bar(total=per_epoch, desc=f"epoch {epoch}/{cfg.epochs}", unit="batch",
                           enabled=cfg.progress and rank == 0, leave=False)  # fmt: skip
        losses: list[float] = []
        for step, chunk in enumerate(batches(stream, batch_size)):
            if step >= per_epoch:
                break
            mine = chunk[rank * local : (rank + 1) * local]
            batch = to_torch(collate(mine), norm, device)
            loss = compute_loss(net, cfg.model, batch, PRIORS, rep.half_extent)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
            bar.update(1)
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
            limit = (
                cfg.max_minutes is not None and time.monotonic() - started > 60 * cfg.max_minutes
            )
            if _any(limit, world, device):
                out_of_time = True
                break
        bar.close()
        if not out_of_time:
            scheduler.step()
        done = epoch if not out_of_time else epoch - 1  # a cut epoch is redone on --resume
        train_loss = float(np.mean(losses)) if losses else float("nan")
        if world > 1:
            t = torch.tensor([train_loss], device=device)
            dist.all_reduce(t)
            train_loss = float(t.item()) / world
        if rank == 0:
            metrics = (validate(model, cfg.model, val_shards, rep, norm, device, batch_size)
                       if val_shards else {"val_loss": float("nan"),
                                           "val_translation_mm": float("nan"),
                                           "val_rotation_deg": float("nan")})  # fmt: skip
            history.append({"epoch": epoch, "complete": int(not out_of_time),
                            "steps": len(losses), "train_loss": train_loss,
                            **metrics, "lr": optimizer.param_groups[0]["lr"],
                            "seconds": round(time.monotonic() - started, 1)})  # fmt: skip
            atomic_torch_save(
                make_payload(
                    cfg.model, model, norm, epoch=done, history=history,
                    optimizer=optimizer.state_dict(), scheduler=scheduler.state_dict(),
                    training=_training_record(cfg, batch_size, world, len(fit_shards)),
                ),
                cfg.out,
            )  # fmt: skip
            write_curves(history, cfg.out)
            _keep_best(history, cfg.out)
            if cfg.progress:
                h = history[-1]
                tqdm.write(f"epoch {epoch}: train loss {train_loss:.4f}, validation loss "
                           f"{h['val_loss']:.4f}, {h['val_translation_mm']:.2f} mm, "
                           f"{h['val_rotation_deg']:.2f} deg")  # fmt: skip
        if world > 1:
            dist.barrier()
        if out_of_time:
            break
    summary = {"model": cfg.model, "epochs_done": done, "out": str(cfg.out),
               "seconds": round(time.monotonic() - started, 1), "stopped_by_budget": out_of_time,
               "history": history[-1] if history else {}}  # fmt: skip
    if world > 1:
        dist.destroy_process_group()
    return summary


def _load_matching(model: PushModel, state: dict[str, torch.Tensor], source: Path) -> int:
    """Copy the tensors of ``state`` whose names and shapes the model shares; refuses a source
    that shares none (another model family)."""
    own = model.state_dict()
    shared = {k: v for k, v in state.items() if k in own and tuple(v.shape) == tuple(own[k].shape)}
    if not shared:
        raise CheckpointError(f"{source}: no weights fit model {type(model).__name__}")
    model.load_state_dict(shared, strict=False)
    return len(shared)


def _training_record(cfg: TrainConfig, batch: int, world: int, shards: int) -> dict[str, Any]:
    record = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()}
    data = cfg.data if isinstance(cfg.data, list) else [cfg.data]
    record.update(data=[str(d) for d in data], batch_size=batch, world_size=world,
                  fit_shards=shards)  # fmt: skip
    return {k: v for k, v in record.items() if v is not None}
