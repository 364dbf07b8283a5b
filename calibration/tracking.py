"""Continuous object rotation between pushes, by registering each mask to the previous one.

A mask's principal axis is ambiguous by 180° (and undefined for near-symmetric shapes), so after
the first frame θ is carried forward: θ_new = θ_old + Δ, where Δ is the rotation that best maps
the previous mask onto the new one about their centroids. Among rotations that fit nearly as
well (a symmetric shape), the smallest is taken, so θ changes no more than the push turned it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Rotations whose overlap is within this of the best count as equally good (symmetry).
TIE = 0.01
COARSE_STEP_DEG = 2.0
FINE_STEP_DEG = 0.25


def _centred(mask: np.ndarray, side: int) -> np.ndarray:
    """The mask as float32 in a `side` x `side` window with its centroid at the window centre."""
    rows, cols = np.nonzero(mask)
    centre = (side - 1) / 2.0
    shift = np.float32([[1, 0, centre - cols.mean()], [0, 1, centre - rows.mean()]])
    return cv2.warpAffine(mask.astype(np.float32), shift, (side, side), flags=cv2.INTER_LINEAR)


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.minimum(a, b).sum() / max(np.maximum(a, b).sum(), 1e-9))


def rotation_between(previous: np.ndarray, current: np.ndarray) -> tuple[float, float]:
    """The rotation Δ (radians, counter-clockwise in the table frame) taking `previous` onto
    `current`, and their overlap (intersection over union of the registered masks)."""
    if not previous.any() or not current.any():
        raise ValueError("both masks must contain the object")
    radius = max(_radius(previous), _radius(current))
    side = int(2 * radius + 7)
    a, b = _centred(previous, side), _centred(current, side)
    centre = ((side - 1) / 2.0, (side - 1) / 2.0)

    def score(delta_deg: float) -> float:
        # Row 0 is the +y edge, so OpenCV's counter-clockwise-on-screen is counter-clockwise
        # in the table frame too.
        turn = cv2.getRotationMatrix2D(centre, delta_deg, 1.0)
        return _overlap(cv2.warpAffine(a, turn, (side, side), flags=cv2.INTER_LINEAR), b)

    coarse = np.arange(-180.0, 180.0, COARSE_STEP_DEG)
    scores = np.array([score(d) for d in coarse])
    best = scores.max()
    # every well-fitting basin, refined; then the smallest rotation among the best
    candidates = []
    for d in coarse[scores >= best - 2 * TIE]:
        fine = np.arange(d - COARSE_STEP_DEG, d + COARSE_STEP_DEG + 1e-9, FINE_STEP_DEG)
        fine_scores = [score(f) for f in fine]
        k = int(np.argmax(fine_scores))
        candidates.append((float(fine[k]), fine_scores[k]))
    top = max(s for _, s in candidates)
    delta, overlap = min((c for c in candidates if c[1] >= top - TIE), key=lambda c: abs(c[0]))
    return math.radians(delta), overlap


def _radius(mask: np.ndarray) -> float:
    rows, cols = np.nonzero(mask)
    return float(np.hypot(rows - rows.mean(), cols - cols.mean()).max()) + 1.0


class RotationTracker:
    """Keeps θ continuous over a sequence of top-down masks of one object."""

    def __init__(self) -> None:
        self.mask: np.ndarray | None = None
        self.theta: float | None = None
        self.last_overlap = float("nan")

    def update(self, mask: np.ndarray, principal_theta: float) -> float:
        """θ for `mask`: its principal axis the first time, the registered rotation after."""
        if self.mask is None or self.theta is None:
            self.theta = principal_theta
        else:
            delta, self.last_overlap = rotation_between(self.mask, mask)
            self.theta = self.theta + delta
        self.mask = mask.copy()
        return self.theta
