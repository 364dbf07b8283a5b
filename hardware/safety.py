"""The safety layer: every command to a pusher is checked against the limits before it moves.

Only positions, speeds and lengths are checked here, against a convex box, so a straight-line
move between two poses inside the box stays inside it. A refused command raises SafetyError with
the reason, and nothing reaches the driver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hardware.config_schema import require
from hardware.errors import SafetyError, TablePlaneError
from hardware.interfaces import Pusher
from hardware.types import PushCommand, PushResult, ToolPose, home_path

#: Limits on what a config may ask for: an arm's reach (m) and an xArm's TCP speed cap (m/s).
MAX_REACH = 2.0
MAX_TCP_SPEED = 1.0
#: Slack for the measured tool pose (encoder and IK noise), m.
CURRENT_POSE_SLACK = 1e-3
#: The steepest plane taken for a table at all (a sanity bound: `table_plane_tolerance` at the
#: workspace's corners bounds the tilt far more tightly, e.g. 5.7° for ±2 cm 40 cm apart).
MAX_PLANE_TILT_DEG = 30.0
#: The largest pusher tip radius a plane's floor is computed for (m).
MAX_TIP_RADIUS = 0.05


@dataclass(frozen=True)
class TablePlane:
    """A fitted table plane in the base frame, with the pusher tip's radius (m): the floor
    under the tip is the plane's highest point within that radius of the tip's x, y.

    `normal` is made a unit vector pointing up; a plane that is not finite, tilted beyond
    `MAX_PLANE_TILT_DEG`, or with a tip radius out of 0..`MAX_TIP_RADIUS` raises SafetyError.
    """

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    tip_radius: float

    def __post_init__(self) -> None:
        values = (*self.point, *self.normal, self.tip_radius)
        if (
            len(self.point) != 3
            or len(self.normal) != 3
            or not all(math.isfinite(float(v)) for v in values)
        ):
            raise SafetyError(f"table plane refused: point {self.point} and normal "
                              f"{self.normal} must be 3 finite numbers each")  # fmt: skip
        length = math.hypot(*self.normal)
        if length < 1e-9:
            raise SafetyError("table plane refused: its normal is the zero vector")
        sign = 1.0 if self.normal[2] >= 0 else -1.0  # the same plane, its normal up
        normal = tuple(sign * float(v) / length for v in self.normal)
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "point", tuple(float(v) for v in self.point))
        tilt = math.degrees(self.tilt)
        if tilt > MAX_PLANE_TILT_DEG:
            raise SafetyError(f"table plane refused: it is tilted {tilt:.1f}° from the base's "
                              f"horizontal (at most {MAX_PLANE_TILT_DEG:.0f}°)")  # fmt: skip
        if not 0 <= self.tip_radius <= MAX_TIP_RADIUS:
            raise SafetyError(f"table plane refused: tip radius {self.tip_radius} m is outside "
                              f"0..{MAX_TIP_RADIUS} m")  # fmt: skip

    @classmethod
    def from_transform(cls, T_base_table: np.ndarray, tip_radius: float) -> TablePlane:
        """From a table frame in the base frame: its origin on the plane, its z axis normal."""
        T = np.asarray(T_base_table, dtype=float)
        if T.shape != (4, 4):
            raise SafetyError(f"table plane refused: T_base_table is {T.shape}, not 4x4")
        point = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
        normal = (float(T[0, 2]), float(T[1, 2]), float(T[2, 2]))
        return cls(point, normal, float(tip_radius))

    @property
    def tilt(self) -> float:
        """Its angle from the base's horizontal (rad)."""
        return math.acos(min(1.0, self.normal[2]))

    @property
    def slope(self) -> float:
        """How much it rises per metre along its steepest direction (tan of the tilt)."""
        return math.hypot(self.normal[0], self.normal[1]) / self.normal[2]

    def height(self, x: float, y: float) -> float:
        """The plane's z at base (x, y) (m)."""
        (px, py, pz), (nx, ny, nz) = self.point, self.normal
        return pz - (nx * (x - px) + ny * (y - py)) / nz

    def highest_under(self, x: float, y: float) -> float:
        """Its highest z within the tip's radius of (x, y): linear in x, y (m)."""
        return self.height(x, y) + self.tip_radius * self.slope


@dataclass(frozen=True)
class SafetyLimits:
    """Limits in the robot base frame: metres and m/s."""

    workspace_min: tuple[float, float, float]
    workspace_max: tuple[float, float, float]
    table_z: float
    table_clearance: float = 0.008
    max_speed: float = 0.1
    max_push_length: float = 0.1
    #: Slower than this is refused: a motion that would take hours is a mistake.
    min_speed: float = 0.001
    #: How far the tool stays above the object's measured top: the tip on its approach, the
    #: tool's other parts while it pushes (m).
    object_clearance: float = 0.02
    #: A fitted table plane further than this from `table_z` at a corner of the workspace's
    #: x, y is refused (m): the config or the camera's calibration is wrong.
    table_plane_tolerance: float = 0.02

    def __post_init__(self) -> None:
        for axis, lo, hi in zip("xyz", self.workspace_min, self.workspace_max, strict=True):
            require(lo < hi, "workspace_max", f"{axis} maximum {hi} is not above minimum {lo}")
            for key, value in (("workspace_min", lo), ("workspace_max", hi)):
                require(
                    abs(value) <= MAX_REACH, key, f"{axis} = {value} m is beyond any arm's reach"
                )
        require(abs(self.table_z) <= MAX_REACH, "table_z", "is beyond any arm's reach")
        require(self.table_clearance >= 0, "table_clearance", "must be >= 0")
        require(0 < self.max_speed <= MAX_TCP_SPEED, "max_speed",
                f"must be within (0, {MAX_TCP_SPEED}] m/s")  # fmt: skip
        require(0 < self.min_speed <= self.max_speed, "min_speed", "must be within (0, max_speed]")
        require(self.max_push_length > 0, "max_push_length", "must be > 0")
        require(0.005 <= self.object_clearance <= 0.2, "object_clearance",
                "must be within 0.005..0.2 m")  # fmt: skip
        require(0.001 <= self.table_plane_tolerance <= 0.1, "table_plane_tolerance",
                "must be within 0.001..0.1 m")  # fmt: skip
        require(
            self.floor_z < self.workspace_max[2],
            "table_clearance",
            "table_z + table_clearance leaves no room below workspace_max z",
        )

    @property
    def floor_z(self) -> float:
        """The lowest height the pusher tip may reach by the config (no plane fitted)."""
        return self.table_z + self.table_clearance

    def floor_at(self, x: float, y: float, plane: TablePlane | None = None) -> float:
        """The lowest height the tip may reach at base (x, y): `floor_z`, or with a fitted
        `plane`, its highest point under the tip + `table_clearance` (m)."""
        if plane is None:
            return self.floor_z
        return plane.highest_under(x, y) + self.table_clearance

    def plane_problem(self, plane: TablePlane) -> str | None:
        """Why a fitted `plane` cannot be the config's table, or None: its largest distance
        from `table_z` at the workspace's x, y corners is over `table_plane_tolerance`. (That
        also bounds its tilt: no separate tilt limit.)"""
        (x0, y0, _), (x1, y1, _) = self.workspace_min, self.workspace_max
        corners = [(x, y) for x in (x0, x1) for y in (y0, y1)]
        offsets = [(plane.height(x, y) - self.table_z, x, y) for x, y in corners]
        off, x, y = max(offsets, key=lambda o: abs(o[0]))
        if abs(off) <= self.table_plane_tolerance:
            return None
        return (
            f"the fitted table plane is {abs(off) * 1000:.1f} mm {'above' if off > 0 else 'below'}"
            f" the config's table_z ({self.table_z} m) at the workspace corner ({x}, {y}) m, more"
            f" than table_plane_tolerance ({self.table_plane_tolerance * 1000:.0f} mm): check "
            "safety.table_z in the rig config, or the camera's calibration (camera.handeye, "
            "T_mount_camera)"
        )

    def pose_problem(
        self,
        pose: ToolPose,
        tolerance: float = 0.0,
        what: str = "target",
        plane: TablePlane | None = None,
    ) -> str | None:
        """Why `pose` is not allowed, or None (`tolerance` m of slack, for measured poses; the
        floor is `plane`'s, once fitted, else the config's)."""
        if not all(math.isfinite(v) for v in pose.values()):
            return f"{what} pose {pose.values()} is not finite"
        for axis, value, lo, hi in zip(
            "xyz", pose.position, self.workspace_min, self.workspace_max, strict=True
        ):
            if not lo - tolerance <= value <= hi + tolerance:
                return f"{what} {axis} = {value:.4f} m is outside the workspace [{lo}, {hi}] m"
        if abs(pose.yaw) > math.pi + 1e-9:
            return f"{what} yaw {math.degrees(pose.yaw):.1f}° is outside [-180°, 180°]"
        floor = self.floor_at(pose.x, pose.y, plane)
        if pose.z < floor - tolerance:
            table = (
                f"table {self.table_z} m"
                if plane is None
                else f"the fitted table plane's {floor - self.table_clearance:.4f} m under the tip"
            )
            return (
                f"{what} z = {pose.z:.4f} m is below the table clearance "
                f"({table} + {self.table_clearance} m)"
            )
        return None

    def speed_problem(self, speed: float) -> str | None:
        if not math.isfinite(speed) or speed <= 0:
            return f"speed {speed} m/s is not a positive number"
        if speed > self.max_speed:
            return f"speed {speed:.4f} m/s exceeds the maximum {self.max_speed} m/s"
        if speed < self.min_speed:
            return f"speed {speed:.6f} m/s is below the minimum {self.min_speed} m/s"
        return None

    def push_problem(
        self,
        command: PushCommand,
        current: ToolPose | None = None,
        plane: TablePlane | None = None,
    ) -> str | None:
        """Why `command` is not allowed from `current`, or None. Each motion is a straight line
        and the box and the floor (flat, or `plane`'s: linear in x, y) are convex, so checking
        both end poses of every segment checks the whole path."""
        length = command.length
        if not math.isfinite(length) or length <= 0:
            return f"push length {length} m is not a positive number"
        if length > self.max_push_length:
            return f"push length {length:.4f} m exceeds the maximum {self.max_push_length} m"
        if not command.approach_z >= command.push_z:
            return f"approach height {command.approach_z} m is below the push height"
        for name, target, speed in command.segments(current):
            problem = self.pose_problem(target, plane=plane) or self.speed_problem(speed)
            if problem:
                return f"{name}: {problem}"
        return None


class SafePusher(Pusher):
    """Wraps any pusher; refuses out-of-limit commands before anything moves.

    Every motion starts from the measured tool pose, so that pose must be inside the limits too
    (with `CURRENT_POSE_SLACK`): an arm found outside them is moved back by hand or pendant.
    The floor is the config's `table_z` + `table_clearance` until a fitted table plane is
    registered (`use_table_plane`), then that plane's.
    """

    def __init__(self, inner: Pusher, limits: SafetyLimits) -> None:
        self._inner = inner
        self.limits = limits
        self._plane: TablePlane | None = None
        self.name = inner.name
        problem = limits.pose_problem(inner.home_pose) or limits.speed_problem(inner.travel_speed)
        if problem:
            raise SafetyError(f"{inner.name} home or travel speed not allowed: {problem}")

    @property
    def table_plane(self) -> TablePlane | None:
        """The fitted table plane the floor follows, once registered."""
        return self._plane

    def use_table_plane(self, T_base_table: np.ndarray, tip_radius: float) -> TablePlane:
        """From now on the floor is this fitted plane's highest point under the tip (of
        `tip_radius`, m) + `table_clearance`. A plane further than `table_plane_tolerance` from
        `table_z` is refused (TablePlaneError, one line) and the floor stays as it was."""
        plane = TablePlane.from_transform(T_base_table, tip_radius)
        problem = self.limits.plane_problem(plane)
        if problem:
            raise TablePlaneError(f"table plane refused, nothing moved: {problem}")
        self._plane = plane
        return plane

    def floor_at(self, x: float, y: float) -> float:
        """The lowest height the tip may reach at base (x, y) now (m)."""
        return self.limits.floor_at(x, y, self._plane)

    def _refuse_if(self, problem: str | None) -> None:
        if problem:
            raise SafetyError(f"refused, nothing moved: {problem}")

    def _current(self) -> ToolPose:
        """The measured tool pose, refused when it lies outside the limits."""
        current = self._inner.tool_pose()
        problem = self.limits.pose_problem(current, CURRENT_POSE_SLACK, "the tool's", self._plane)
        if problem:
            self._refuse_if(f"{problem}; bring the arm back inside by hand or with the pendant")
        return current

    def move_to(self, pose: ToolPose, speed: float) -> None:
        problem = self.limits.pose_problem(pose, plane=self._plane)
        self._refuse_if(problem or self.limits.speed_problem(speed))
        self._current()
        self._inner.move_to(pose, speed)

    def push(self, command: PushCommand) -> PushResult:
        self._refuse_if(self.limits.push_problem(command, self._current(), self._plane))
        return self._inner.push(command)

    def home(self) -> None:
        path = home_path(self._current(), self._inner.home_pose)
        for target in path:
            self._refuse_if(self.limits.pose_problem(target, plane=self._plane))
        self._refuse_if(self.limits.speed_problem(self._inner.travel_speed))
        self._inner.home()

    # -- pass-through --
    def connect(self) -> None:
        self._inner.connect()

    def disconnect(self) -> None:
        self._inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return self._inner.is_connected

    @property
    def home_pose(self) -> ToolPose:
        return self._inner.home_pose

    @property
    def travel_speed(self) -> float:
        return self._inner.travel_speed

    def tool_pose(self) -> ToolPose:
        return self._inner.tool_pose()

    def settle(self, seconds: float) -> float:
        return self._inner.settle(seconds)

    def stop(self) -> None:
        self._inner.stop()

    def emergency_stop(self) -> None:
        self._inner.emergency_stop()

    def clear_emergency_stop(self) -> None:
        self._inner.clear_emergency_stop()

    @property
    def estopped(self) -> bool:
        return self._inner.estopped

    def clear_error(self) -> None:
        self._inner.clear_error()
