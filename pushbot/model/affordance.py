"""Push-affordance prediction for the planner: priors in, predicted outcomes of many pushes out.

World-frame interface: a top-down object mask (the simulator's or perception's, centred on the
table origin), pusher start/end points in the table frame, outcomes as (dx, dy) of the mask
centroid in table axes and dθ. The conversion to the model's crop frame happens here only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hardware.errors import InvalidInputError
from pushbot.model.checkpoint import LoadedModel, load_checkpoint
from pushbot.model.predictors import PhysicsPredictor
from pushbot.model.representation import crop_mask, mask_centroid, to_crop_frame
from sim_backend.geometry import perimeter_points, pusher_path
from sim_backend.planar import DATASET_SETTINGS, SimSettings

REPRESENTATIVE_POINTS = 100
REPRESENTATIVE_ANGLES_DEG: tuple[float, ...] = (0.0, 30.0, -30.0, 60.0, -60.0)
PUSH_LENGTH_M = 0.03


@dataclass(frozen=True)
class Actions:
    """Pushes in the table frame: contact, inward normal, angle from it, pusher start and end."""

    contacts: np.ndarray
    normals: np.ndarray
    angles: np.ndarray
    starts: np.ndarray
    ends: np.ndarray

    def __len__(self) -> int:
        return len(self.angles)


def make_actions(
    contacts: np.ndarray,
    normals: np.ndarray,
    angles: np.ndarray,
    length: float = PUSH_LENGTH_M,
    settings: SimSettings = DATASET_SETTINGS,
) -> Actions:
    """Pusher paths for the given contacts (the simulator's convention, see ``pusher_path``)."""
    starts, ends = pusher_path(
        contacts, normals, angles, length, settings.pusher_radius, settings.approach_gap
    )
    return Actions(contacts, normals, np.asarray(angles, dtype=float), starts, ends)


def representative_actions(
    vertices_world: np.ndarray,
    points: int = REPRESENTATIVE_POINTS,
    angles_deg: Sequence[float] = REPRESENTATIVE_ANGLES_DEG,
    length: float = PUSH_LENGTH_M,
) -> Actions:
    """``points`` evenly spaced contour points x ``angles_deg`` from the normal (paper §4.3)."""
    s = (np.arange(points) + 0.5) / points
    contacts, normals = perimeter_points(vertices_world, s)
    k = len(angles_deg)
    angles = np.tile(np.radians(np.asarray(angles_deg, dtype=float)), points)
    return make_actions(np.repeat(contacts, k, 0), np.repeat(normals, k, 0), angles, length)


class AffordancePredictor:
    """A loaded model with one object's priors; ``predict`` answers for any batch of pushes."""

    def __init__(self, loaded: LoadedModel, device: str | torch.device = "cpu") -> None:
        if loaded.model.needs_properties:
            raise InvalidInputError(
                f"model {loaded.name!r} needs the object's true physical properties, which are "
                "unknown for a new object; use a few-shot model such as 'anp'"
            )
        self.loaded = loaded
        self.device = torch.device(device)
        self.loaded.model.to(self.device).eval()
        self._batch: dict[str, torch.Tensor] | None = None
        self._centre = np.zeros(2)
        self._physics = None
        if loaded.model.needs_physics:
            self._physics = PhysicsPredictor()

    @classmethod
    def from_checkpoint(cls, path: Path | None = None) -> AffordancePredictor:
        return cls(load_checkpoint(path))

    @property
    def has_uncertainty(self) -> bool:
        return self.loaded.model.loss == "nll"

    @property
    def name(self) -> str:
        return self.loaded.name

    def identified(self) -> dict | None:
        """The mechanics a ``hybrid`` model's physics part identified (None for others)."""
        return None if self._physics is None else self._physics.identified()

    def set_object(
        self,
        mask: np.ndarray,
        metres_per_pixel: float,
        prior_starts: np.ndarray,
        prior_ends: np.ndarray,
        prior_outcomes: np.ndarray,
    ) -> None:
        """The object's top-down mask and its prior pushes (table frame; outcomes: centroid motion
        in table axes and dθ)."""
        prior_outcomes = np.asarray(prior_outcomes, dtype=float)
        if prior_outcomes.ndim != 2 or prior_outcomes.shape[1] != 3 or len(prior_outcomes) < 1:
            raise InvalidInputError("priors need an (m, 3) array of (dx, dy, dθ), m >= 1")
        if not np.all(np.isfinite(prior_outcomes)):
            raise InvalidInputError("prior outcomes contain NaN or infinite values")
        rep = self.loaded.representation
        self._centre = mask_centroid(mask, metres_per_pixel)
        crop = crop_mask(mask, metres_per_pixel, self._centre, 0.0, rep)
        scale = self.loaded.normalisation.scale().numpy()
        dev = self.device
        self._batch = {
            "mask": torch.from_numpy(crop[None]).to(dev),
            "starts": self._points(prior_starts),
            "ends": self._points(prior_ends),
            "outcomes": torch.from_numpy((prior_outcomes / scale)[None].astype(np.float32)).to(dev),
            "properties": torch.zeros(1, 8, device=dev),
        }
        if self._physics is not None:
            self._physics.set_object(mask, metres_per_pixel, prior_starts, prior_ends,
                                     prior_outcomes)  # fmt: skip
            self._batch["physics"] = self._physics_tensor(prior_starts, prior_ends)
            rms = self._physics.fit.residual_rms / scale
            self._batch["physics_rms"] = torch.from_numpy(rms[None].astype(np.float32)).to(dev)

    def _physics_tensor(self, starts: np.ndarray, ends: np.ndarray) -> torch.Tensor:
        """The physics model's prediction of the pushes, normalised, (1, n, 3)."""
        mean, _ = self._physics.predict(starts, ends)
        scale = self.loaded.normalisation.scale().numpy()
        return torch.from_numpy((mean / scale)[None].astype(np.float32)).to(self.device)

    def _points(self, world: np.ndarray) -> torch.Tensor:
        crop = to_crop_frame(np.asarray(world, dtype=float), self._centre, 0.0)
        return torch.from_numpy(crop[None].astype(np.float32)).to(self.device)

    @torch.inference_mode()
    def predict(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (NaN for models without one) of (dx, dy, dθ) for each push, table axes."""
        if self._batch is None:
            raise InvalidInputError("set_object() must be called before predict()")
        b = self._batch
        priors = b["starts"].shape[1]
        n = len(starts)
        batch = {
            "mask": b["mask"],
            "starts": torch.cat([b["starts"], self._points(starts)], 1),
            "ends": torch.cat([b["ends"], self._points(ends)], 1),
            "outcomes": torch.cat([b["outcomes"], b["outcomes"].new_zeros(1, n, 3)], 1),
            "properties": b["properties"],
        }
        if self._physics is not None:
            batch["physics"] = torch.cat([b["physics"], self._physics_tensor(starts, ends)], 1)
            batch["physics_rms"] = b["physics_rms"]
        mean, std, _ = self.loaded.model(batch, priors=priors)
        scale = self.loaded.normalisation.scale(self.device)
        mean_w = (mean[0] * scale).cpu().numpy().astype(float)
        std_w = (
            (std[0] * scale).cpu().numpy().astype(float)
            if std is not None
            else np.full_like(mean_w, np.nan)
        )
        return mean_w, std_w
