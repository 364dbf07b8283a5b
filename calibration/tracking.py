"""Continuous object rotation between pushes, by registering each mask to the previous one.

A mask's principal axis is ambiguous by 180° (and undefined for near-symmetric shapes), so after
the first frame θ is carried forward. Each new mask is registered (rotation about the centroids)
to the first one, which does not drift as chaining frame to frame would; among the rotations
that fit nearly as well (a symmetric shape), the one nearest the previous θ is taken, so θ
changes no more than the push turned it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from hardware.errors import InvalidInputError

#: Rotations whose overlap is within this of the best count as equally good (symmetry).
TIE = 0.03
#: ... and within this when a cue beside the mask chooses among them (`update(prefer=)`).
CUE_TIE = 0.06
COARSE_STEP_DEG = 2.0
SMOOTHING_PX = 1.0
#: Below this overlap the new mask is not the tracked object (or perception failed).
MIN_OVERLAP = 0.7
FINE_STEP_DEG = 0.25


def _centred(mask: np.ndarray, side: int) -> np.ndarray:
    """The mask, smoothed, as float32 in a `side` x `side` window centred on its centroid.

    Smoothing first makes every rotation lose as little to interpolation as every other: on the
    raw pixels, turns by multiples of 90° stay sharp and outscore the true rotation.
    """
    rows, cols = np.nonzero(mask)
    centre = (side - 1) / 2.0
    shift = np.float32([[1, 0, centre - cols.mean()], [0, 1, centre - rows.mean()]])
    smooth = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), SMOOTHING_PX)
    return cv2.warpAffine(smooth, shift, (side, side), flags=cv2.INTER_LINEAR)


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.minimum(a, b).sum() / max(np.maximum(a, b).sum(), 1e-9))


def rotation_candidates(
    previous: np.ndarray, current: np.ndarray, tie: float = TIE
) -> list[tuple[float, float]]:
    """Rotations Δ (radians, counter-clockwise in the table frame) taking `previous` onto
    `current` about their centroids, with their overlap (IoU of the registered masks): the
    best, and any others within `tie` of it (symmetries)."""
    if not previous.any() or not current.any():
        raise ValueError("both masks must contain the object")
    radius = max(_radius(previous), _radius(current))
    side = int(2 * radius + 7)
    before, after = _centred(previous, side), _centred(current, side)
    centre = ((side - 1) / 2.0, (side - 1) / 2.0)

    def turn(image: np.ndarray, delta_deg: float) -> np.ndarray:
        # Row 0 is the +y edge, so OpenCV's counter-clockwise-on-screen is counter-clockwise
        # in the table frame too.
        matrix = cv2.getRotationMatrix2D(centre, delta_deg, 1.0)
        return cv2.warpAffine(image, matrix, (side, side), flags=cv2.INTER_LINEAR)

    def score(delta_deg: float) -> float:
        return _overlap(turn(before, delta_deg), after)

    def interpolation_loss(delta_deg: float) -> float:
        """What turning by this angle alone costs the overlap (none at multiples of 90°): half
        of a turn there and back."""
        return (1.0 - _overlap(turn(turn(before, delta_deg), -delta_deg), before)) / 2

    coarse = np.arange(-180.0, 180.0, COARSE_STEP_DEG)
    scores = np.array([score(d) for d in coarse])
    best = scores.max()
    # every well-fitting basin, refined; then the smallest rotation among the best
    candidates, slopes = [], []
    for d in coarse[scores >= best - 2 * tie]:
        fine = np.arange(d - COARSE_STEP_DEG, d + COARSE_STEP_DEG + 1e-9, FINE_STEP_DEG)
        fine_scores = [score(f) for f in fine]
        k = int(np.argmax(fine_scores))
        # a parabola through the best and its neighbours: sub-step resolution
        if 0 < k < len(fine) - 1:
            left, peak, right = fine_scores[k - 1], fine_scores[k], fine_scores[k + 1]
            curvature = left - 2 * peak + right
            offset = 0.5 * (left - right) / curvature if curvature < 0 else 0.0
            candidates.append((float(fine[k] + offset * FINE_STEP_DEG), peak))
        else:  # the window's edge: on the slope of a peak that a neighbouring start finds
            slopes.append((float(fine[k]), fine_scores[k]))
    candidates = candidates or slopes
    # scores made comparable across angles, then one per basin (neighbouring coarse starts
    # refine to the same rotation)
    candidates = [(d, s + interpolation_loss(d)) for d, s in candidates]
    distinct: list[tuple[float, float]] = []
    for d, s in sorted(candidates, key=lambda c: -c[1]):
        if all(abs((d - e + 180.0) % 360.0 - 180.0) > 2 * COARSE_STEP_DEG for e, _ in distinct):
            distinct.append((d, s))
    top = distinct[0][1]
    return [(math.radians(d), s) for d, s in distinct if s >= top - tie]


def rotation_between(previous: np.ndarray, current: np.ndarray) -> tuple[float, float]:
    """The smallest of the best-fitting rotations taking `previous` onto `current`, and its
    overlap."""
    return min(rotation_candidates(previous, current), key=lambda c: abs(c[0]))


def _radius(mask: np.ndarray) -> float:
    rows, cols = np.nonzero(mask)
    return float(np.hypot(rows - rows.mean(), cols - cols.mean()).max()) + 1.0


class RotationTracker:
    """Keeps θ continuous over a sequence of top-down masks of one object."""

    def __init__(self) -> None:
        self.reference: np.ndarray | None = None
        self.reference_theta = 0.0
        self.theta: float | None = None
        self.last_overlap = float("nan")

    def restore(self, reference: np.ndarray, reference_theta: float, theta: float) -> None:
        """Continue an earlier tracker (a resumed session): its first mask and θ, and its last θ."""
        self.reference, self.reference_theta = reference.copy(), float(reference_theta)
        self.theta = float(theta)

    def update(
        self, mask: np.ndarray, principal_theta: float,
        prefer: Callable[[float], float] | None = None,
    ) -> float:  # fmt: skip
        """θ for `mask`: its principal axis the first time, registered to the first mask after.
        Among rotations that fit equally well (a symmetric shape), the one `prefer` scores
        lowest (for example, how far the pushed point of the object would be from where the
        pusher ended), else the one nearest the previous θ."""
        if self.reference is None or self.theta is None:
            self.reference, self.reference_theta = mask.copy(), principal_theta
            self.theta = principal_theta
            return self.theta
        previous = self.theta
        options = []
        # with a cue, rotations twice as far below the best still count: the mask seen at the
        # reference's own angle matches it best by its pixels alone (a cross turned by 90°:
        # 0.959 against the unturned 0.992)
        tie = TIE if prefer is None else CUE_TIE
        for delta, overlap in rotation_candidates(self.reference, mask, tie):
            theta = self.reference_theta + delta
            theta += 2 * math.pi * round((previous - theta) / (2 * math.pi))  # nearest turn
            score = abs(theta - previous) if prefer is None else prefer(theta)
            options.append((score, theta, overlap))
        _, theta, overlap = min(options)
        if overlap < MIN_OVERLAP:
            raise InvalidInputError(
                f"the object's new mask matches the tracked one by {overlap:.2f} (IoU) at best: "
                "is it the same object, seen whole?"
            )
        self.theta, self.last_overlap = theta, overlap
        return self.theta
