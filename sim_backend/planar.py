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
    #: Where the support spheres sit (`sim_backend.supports.support_layout`): `hull_corners`
    #: (the footprint's hull corners plus equal-area centres, at most 15) or `equal_area` (9
    #: equal-area centres, the layout before dataset version 3).
    support_layout: str = "hull_corners"
    support_radius: float = 0.001
    #: The share of the weight a hull-corner support carries at rest, as a fraction of an
    #: interior one's (they stand higher by the rest of the sink): the corners carry the object
    #: when its CoM is near the rim, while the pressure stays close to uniform.
    corner_load: float = 0.3
    #: How far the supports sink into the floor, together, under the object's weight (m).
    support_sink: float = 3.0e-6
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
    #: The yaw-inertia ratio the solver is given (None: the object's own). Quasi-static pushing
    #: does not depend on the inertia, but pybullet's floor friction holds a light object's yaw
    #: (docs/sim-inertia-investigation.md): with 1, every drawn ratio pushes as a uniform plate
    #: does, and the drawn ratio is a recorded property with no effect on any outcome.
    solver_inertia_ratio: float | None = 1.0


#: The paper's quasi-static setting: 6 mm/s, at pybullet's default 240 Hz, 50 solver iterations.
REFERENCE_SETTINGS = SimSettings()
#: The dataset's setting: 12 mm/s and 20 solver iterations stayed within 0.45 mm / 0.26° of the
#: reference on 80 pushes over four shapes; 15 mm/s and 15 iterations did not (docs/simulator.md).
DATASET_SETTINGS = replace(REFERENCE_SETTINGS, push_speed=0.012, solver_iterations=20)
#: The dataset's setting before version 3: 9 equal-area supports on a softer floor, the drawn
#: yaw inertia given to the solver (for side-by-side figures; issue 27).
LEGACY_SETTINGS = replace(
    DATASET_SETTINGS, support_layout="equal_area", support_sink=1.0e-4, solver_inertia_ratio=None,
    corner_load=1.0,
)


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
