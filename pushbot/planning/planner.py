"""The push planner of §4.3: a push-affordance map once per object, then one greedy step per push.

Everything is in the table frame. The object's pose is (x, y, θ) of its mask centroid and its
tracked rotation; the map's actions are kept in the object's frame at the time the map was made,
so they follow the object as it moves and turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from calibration.outline import mask_contour
from pushbot.model.affordance import PUSH_LENGTH_M, make_actions, representative_actions
from pushbot.model.predictors import Predictor

PlannerKind = Literal["proposed", "baseline"]


@dataclass(frozen=True)
class PlannerConfig:
    """The paper's settings (§4.3, §5.5)."""

    lambda_: float = 1.0
    top_k: int = 5
    candidates: int = 100
    #: Efficient actions closer than this in contact (m) and direction (deg) are duplicates.
    nms_contact_m: float = 0.01
    nms_angle_deg: float = 20.0
    threshold_m: float = 0.03
    #: For a pose target: the heading must be within this too (deg).
    heading_threshold_deg: float = 10.0
    max_steps: int = 14


DEFAULT_CONFIG = PlannerConfig()
#: Pushes allowed for a pose target by default (a position keeps the paper's 14): turning the
#: object takes pushes of its own.
POSE_MAX_STEPS = 20


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def rotate_std(std_xy: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Per-axis std of (..., 2) independent components after turning them by ``R``:
    ``sqrt(R² σ²)`` (the diagonal of R diag(σ²) Rᵀ)."""
    return np.sqrt(np.asarray(std_xy, float) ** 2 @ (np.asarray(R) ** 2).T)


@dataclass
class AffordanceMap:
    """Representative actions in the object's frame, with their predicted outcomes."""

    contacts: np.ndarray  # (n, 2) relative to the centroid, object axes at map time
    normals: np.ndarray  # (n, 2) inward unit normals, same axes
    angles: np.ndarray  # (n,) from the normal, CCW positive
    mean: np.ndarray  # (n, 3) predicted (dx, dy) in those axes and dθ
    std: np.ndarray  # (n, 3)
    efficient: np.ndarray  # indices of the efficient actions {a*}
    starts: np.ndarray  # (n, 2) pusher paths in the predictor's (mask-centred) frame at map time
    ends: np.ndarray
    theta: float = 0.0  # the object's θ when the map was made

    def outline(self) -> np.ndarray:
        """(K, 2) the contour points the actions sit on, each once, in their order round the
        outline (relative to the centroid, the object's axes as `contacts`)."""
        _, first = np.unique(self.contacts.round(9), axis=0, return_index=True)
        return self.contacts[np.sort(first)]

    @property
    def mean_translation(self) -> float:
        return float(np.linalg.norm(self.mean[:, :2], axis=1).mean())

    def world(self, index: int, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Contact, inward normal and angle of action `index` on the object at `pose`."""
        R = rotation(float(pose[2]))
        return (
            pose[:2] + R @ self.contacts[index],
            R @ self.normals[index],
            float(self.angles[index]),
        )

    def world_paths(self, pose: np.ndarray, length: float = PUSH_LENGTH_M) -> tuple[Any, Any]:
        """Every action's pusher start and end (table frame) on the object at `pose`."""
        R = rotation(float(pose[2]))
        actions = make_actions(pose[:2] + self.contacts @ R.T, self.normals @ R.T, self.angles,
                               length)  # fmt: skip
        return actions.starts, actions.ends


def build_map(
    predictor: Predictor,
    mask: np.ndarray,
    metres_per_pixel: float,
    centre: tuple[float, float],
    pose: np.ndarray,
    config: PlannerConfig = DEFAULT_CONFIG,
) -> AffordanceMap:
    """The push-affordance map of the object seen in `mask` at `pose` (priors already set)."""
    polygon = mask_contour(mask, metres_per_pixel, centre) - np.asarray(centre)
    actions = representative_actions(polygon)
    mean, std = predictor.predict(actions.starts, actions.ends)
    R_back = rotation(-float(pose[2]))
    centroid = pose[:2] - np.asarray(centre)
    contacts = (actions.contacts - centroid) @ R_back.T
    normals = actions.normals @ R_back.T
    amap = AffordanceMap(contacts, normals, actions.angles, mean, std, np.zeros(0, int),
                         actions.starts, actions.ends, float(pose[2]))  # fmt: skip
    set_outcomes(amap, mean, std, config, table_axes=True)
    return amap


def set_outcomes(
    amap: AffordanceMap,
    mean: np.ndarray,
    std: np.ndarray,
    config: PlannerConfig = DEFAULT_CONFIG,
    table_axes: bool = False,
) -> None:
    """Give the map (new) outcomes, in table axes at map time or already in the object's axes,
    and recompute its efficient actions."""
    if not np.all(np.isfinite(std)):
        std = np.ones_like(mean)  # a model without uncertainty: all equally certain
    if table_axes:
        R_back = rotation(-amap.theta)
        mean = np.c_[mean[:, :2] @ R_back.T, mean[:, 2]]
        std = np.c_[rotate_std(std[:, :2], R_back), std[:, 2]]
    amap.mean, amap.std = np.asarray(mean, float), np.asarray(std, float)
    amap.efficient = efficient_actions(amap, config)


def efficient_actions(amap: AffordanceMap, config: PlannerConfig) -> np.ndarray:
    """Rank by translating effect, keep the top `candidates`, order them by uncertainty and
    suppress near-duplicates in contact and direction (non-maximum suppression)."""
    translation = np.linalg.norm(amap.mean[:, :2], axis=1)
    top = np.argsort(-translation)[: config.candidates]
    uncertainty = np.linalg.norm(amap.std[top, :2], axis=1)
    kept: list[int] = []
    for i in top[np.argsort(uncertainty)]:
        direction = _direction(amap, i)
        duplicate = any(
            np.linalg.norm(amap.contacts[i] - amap.contacts[j]) < config.nms_contact_m
            and math.degrees(math.acos(np.clip(direction @ _direction(amap, j), -1, 1)))
            < config.nms_angle_deg
            for j in kept
        )
        if not duplicate:
            kept.append(int(i))
    return np.array(kept, dtype=int)


def _direction(amap: AffordanceMap, i: int) -> np.ndarray:
    return rotation(float(amap.angles[i])) @ amap.normals[i]


def costs(
    amap: AffordanceMap,
    pose: np.ndarray,
    target: np.ndarray,
    kind: PlannerKind = "proposed",
    config: PlannerConfig = DEFAULT_CONFIG,
) -> np.ndarray:
    """Eq. 6 for every representative action (Eqs. 7-9 inside); the baseline's first term only."""
    R = rotation(float(pose[2]))
    v_p = amap.mean[:, :2] @ R.T  # predicted displacements now, table axes
    v_d = np.asarray(target, dtype=float) - pose[:2]
    v_d_after = v_d - v_p  # Eq. 8
    first = np.linalg.norm(v_d_after, axis=1) / max(amap.mean_translation, 1e-9)
    if kind == "baseline":
        return first
    best = amap.efficient[int(np.argmax(v_p[amap.efficient] @ v_d))]  # Eq. 7
    turns = amap.mean[:, 2]
    c, s = np.cos(turns), np.sin(turns)
    v = v_p[best]
    v_p_after = np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]], axis=1)  # Eq. 9
    norms = np.linalg.norm(v_d_after, axis=1) * np.linalg.norm(v_p_after, axis=1)
    cosine = np.einsum("ij,ij->i", v_d_after, v_p_after) / np.maximum(norms, 1e-12)
    return first - config.lambda_ * cosine  # Eq. 6


def choose(
    amap: AffordanceMap,
    pose: np.ndarray,
    target: np.ndarray,
    rng: np.random.Generator,
    kind: PlannerKind = "proposed",
    config: PlannerConfig = DEFAULT_CONFIG,
    phi: np.ndarray | None = None,
) -> int:
    """The action to execute: one of the `top_k` lowest-cost, sampled by a softmax over their
    (negated, normalised) uncertainties, so the more certain are likelier. `phi`: the costs,
    where the caller already has them."""
    if phi is None:
        phi = costs(amap, pose, target, kind, config)
    top = np.argsort(phi)[: config.top_k]
    top = top[np.isfinite(phi[top])] if np.isfinite(phi[top[0]]) else top  # left-out: inf
    sigma = np.linalg.norm(amap.std[top, :2], axis=1)
    logits = -sigma / max(float(sigma.mean()), 1e-12)
    p = np.exp(logits - logits.max())
    return int(rng.choice(top, p=p / p.sum()))
