"""The push simulation's settings and planar pose arithmetic, without pybullet (so that a real
rig's code can use them without loading the simulator)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: A push that tilts the object more than this has tipped it (10°): no longer planar.
TIPPED_RAD = math.radians(10.0)


@dataclass(frozen=True)
class SimSettings:
    """Numerical settings of the push simulation (SI units)."""

    time_step: float = 1.0 / 240.0
    push_speed: float = 0.006
    solver_iterations: int = 50
    support_points: int = 9
    support_radius: float = 0.001
    support_sink: float = 1.0e-4
    settle_time: float = 0.05
    rest_time: float = 0.1
    approach_gap: float = 0.001
    pusher_radius: float = 0.00475
    thickness: float = 0.02
    cone_friction: bool = True
    #: Tip stops (docs/simulator.md): invisible feet this far above the floor at rest (None:
    #: none), this far outside the footprint's convex hull, so that no push can tip the object.
    tip_stop_gap: float | None = 0.002
    tip_stop_reach: float = 0.015


#: The paper's quasi-static setting: 6 mm/s, at pybullet's default 240 Hz, 50 solver iterations.
REFERENCE_SETTINGS = SimSettings()
#: The dataset's setting: 12 mm/s and 20 solver iterations stayed within 0.45 mm / 0.26° of the
#: reference on 80 pushes over four shapes; 15 mm/s and 15 iterations did not (docs/simulator.md).
DATASET_SETTINGS = replace(REFERENCE_SETTINGS, push_speed=0.012, solver_iterations=20)


def wrap_angle(theta: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def relative_pose(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """(dx, dy, dθ) of `after` expressed in the frame of `before` (both world (x, y, θ))."""
    d = rotation(before[2]).T @ (after[:2] - before[:2])
    return np.array([d[0], d[1], wrap_angle(after[2] - before[2])])
