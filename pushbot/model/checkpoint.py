"""Versioned model checkpoints: config, weights, normalisation; loaded with ``weights_only``.

A checkpoint is a plain dict of tensors, numbers and strings written by ``torch.save``::

    {"format": "pushbot-affordance", "version": 1, "model": NAME, "backbone": ...,
     "representation": {...}, "normalisation": {"translation_m", "rotation_rad"},
     "state_dict": {...}, "epoch": int, "history": [...], "training": {...},
     "optimizer"/"scheduler": state (absent in a shipped checkpoint)}
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from hardware.errors import InvalidInputError
from pushbot.errors import CheckpointError
from pushbot.model.registry import TRAINABLE, PushModel
from pushbot.model.representation import RepresentationConfig
from pushbot_base.files import atomic_write

FORMAT = "pushbot-affordance"
VERSION = 1
#: The default model: whichever of `hybrid` and `anp` was better on the validation split
#: (docs/model.md); `anp.pt`, the paper's model, ships beside it.
SHIPPED_NAME = "hybrid.pt"


def shipped_checkpoint() -> Path:
    """The checkpoint that ships inside the package as the default (trained ``hybrid``)."""
    return Path(str(resources.files("pushbot") / "checkpoints" / SHIPPED_NAME))


def checkpoint_label(path: Path | None) -> str:
    """How a report names a checkpoint: relative to the repository when it lies inside it (the
    shipped one: `pushbot/checkpoints/hybrid.pt`), otherwise as given, never this machine's root."""
    path = Path(path) if path is not None else shipped_checkpoint()
    root = Path(__file__).resolve().parents[2]
    try:
        return path.resolve().relative_to(root).as_posix()
    except ValueError:
        return str(path)


@dataclass(frozen=True)
class Normalisation:
    """Scales that bring outcomes to about unit size for the networks."""

    translation_m: float
    rotation_rad: float

    def scale(self, device: torch.device | None = None) -> torch.Tensor:
        return torch.tensor(
            [self.translation_m, self.translation_m, self.rotation_rad], device=device
        )


@dataclass
class LoadedModel:
    name: str
    model: PushModel
    normalisation: Normalisation
    representation: RepresentationConfig
    payload: dict[str, Any]


def build_model(name: str, representation: RepresentationConfig, backbone: str) -> PushModel:
    if name not in TRAINABLE:
        raise InvalidInputError(f"unknown model {name!r}; trainable: {', '.join(TRAINABLE)}")
    return TRAINABLE[name].build(representation, backbone)


def atomic_torch_save(payload: dict[str, Any], path: Path) -> None:
    """`torch.save` whole or not at all, fsync'ed; creates the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: torch.save(payload, tmp), durable=True)


def make_payload(
    name: str,
    model: PushModel,
    normalisation: Normalisation,
    **extra: Any,
) -> dict[str, Any]:
    base = getattr(model, "module", model)  # unwrap DistributedDataParallel
    state = base.state_dict()
    return {
        "format": FORMAT,
        "version": VERSION,
        "model": name,
        "backbone": base.backbone,
        "representation": base.representation.as_dict(),
        "normalisation": {
            "translation_m": normalisation.translation_m,
            "rotation_rad": normalisation.rotation_rad,
        },
        "state_dict": {k: v.detach().cpu() for k, v in state.items()},
        **extra,
    }


def read_payload(path: Path) -> dict[str, Any]:
    """The checkpoint dict, checked for format and version; never unpickles code."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path}: not a readable checkpoint (not a torch zip archive)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - corrupt zip, pickle, EOF, ... all mean the same
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({first[:120]})") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a pushbot affordance checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {payload.get('version')!r}, this pushbot reads {VERSION}"
        )
    for key in ("model", "backbone", "representation", "normalisation", "state_dict"):
        if key not in payload:
            raise CheckpointError(f"{path}: checkpoint lacks {key!r}")
    return payload


def load_checkpoint(path: Path | None = None, device: str | torch.device = "cpu") -> LoadedModel:
    """A model ready for inference (eval mode) from ``path`` (default: the shipped checkpoint)."""
    path = Path(path) if path is not None else shipped_checkpoint()
    payload = read_payload(path)
    name = payload["model"]
    if name not in TRAINABLE:
        raise CheckpointError(f"{path}: unknown model {name!r}")
    try:
        representation = RepresentationConfig(**payload["representation"])
        norm = Normalisation(**payload["normalisation"])
    except (TypeError, InvalidInputError) as err:
        raise CheckpointError(f"{path}: bad representation or normalisation ({err})") from err
    if not (norm.translation_m > 0 and norm.rotation_rad > 0):
        raise CheckpointError(f"{path}: normalisation scales must be positive")
    model = build_model(name, representation, payload["backbone"])
    try:
        model.load_state_dict(payload["state_dict"])
    except (RuntimeError, TypeError, AttributeError, KeyError) as err:
        detail = " ".join(line.strip() for line in str(err).strip().splitlines()[:2])[:160]
        raise CheckpointError(f"{path}: weights do not match model {name!r} ({detail})") from err
    model.to(device).eval()
    return LoadedModel(name, model, norm, representation, payload)


def export_checkpoint(source: Path, destination: Path) -> Path:
    """Copy a checkpoint without its optimizer and scheduler state (what ships)."""
    payload = read_payload(source)
    payload.pop("optimizer", None)
    payload.pop("scheduler", None)
    atomic_torch_save(payload, destination)
    return destination
