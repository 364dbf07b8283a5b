"""Planning targets: `X,Y[,DEG]` parsed and checked against the workspace, or chosen at a
distance. DEG is the heading the object should end at: its θ as pushbot tracks it (table frame,
counter-clockwise from +x; the pose `perceive` and the recordings show)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hardware.errors import InvalidInputError


def parse_target(spec: str, workspace_min: Any, workspace_max: Any) -> np.ndarray:
    """A `--target X,Y` (table frame, m) or `X,Y,DEG` (and the heading, degrees): (x, y) or
    (x, y, θ rad), refused unless numbers, finite and inside the workspace."""
    parts = spec.split(",")
    if len(parts) not in (2, 3):
        raise InvalidInputError(f"--target must be X,Y in metres or X,Y,DEG (DEG: the heading "
                                f"in degrees), got {spec!r}")  # fmt: skip
    try:
        target = np.array([float(v) for v in parts[:2]])
    except ValueError:
        raise InvalidInputError(f"--target must be X,Y in metres, got {spec!r}") from None
    if len(parts) == 3:
        try:
            heading = float(parts[2])
        except ValueError:
            raise InvalidInputError(f"--target's heading must be a number of degrees, got "
                                    f"{parts[2].strip()!r}") from None  # fmt: skip
        if not np.isfinite(heading):
            raise InvalidInputError("--target's heading must be finite")
        target = np.r_[target, np.radians(heading)]
    if not np.all(np.isfinite(target)):
        raise InvalidInputError("--target must be finite")
    (x0, y0), (x1, y1) = workspace_min[:2], workspace_max[:2]
    if not (x0 <= target[0] <= x1 and y0 <= target[1] <= y1):
        raise InvalidInputError(f"target ({target[0]:.3f}, {target[1]:.3f}) m is outside the "
                                f"workspace x {x0}..{x1}, y {y0}..{y1}: unreachable")  # fmt: skip
    return target


def target_from_spec(
    spec: str | None, pose: np.ndarray, distance: float, limits: Any, seed: int = 0
) -> np.ndarray:
    """`X,Y` in the table frame, or (None) a point `distance` from the object inside the
    workspace, 5 cm in from its edges, in a seeded direction that leaves room around it."""
    if spec:
        return parse_target(spec, limits.workspace_min, limits.workspace_max)
    # of the directions whose target lies inside the workspace, one of those (seeded) that
    # keep the target nearly as far from the edges as the best: room to push around it
    lo, hi = np.array(limits.workspace_min[:2]), np.array(limits.workspace_max[:2])
    angles = np.radians(np.arange(0, 360, 5))
    targets = pose[:2] + distance * np.c_[np.cos(angles), np.sin(angles)]
    clearance = np.minimum(targets - lo, hi - targets).min(axis=1)
    if clearance.max() < 0.05:
        raise InvalidInputError(f"no target {distance} m from the object at ({pose[0]:.3f}, "
                                f"{pose[1]:.3f}) fits 5 cm inside the workspace: move the "
                                "object or give --target")  # fmt: skip
    good = np.flatnonzero(clearance >= clearance.max() - 0.02)
    return targets[int(np.random.default_rng(seed).choice(good))]
