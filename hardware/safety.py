"""The safety layer: every command to a pusher is checked against the limits before it moves.

Only positions, speeds and lengths are checked here, against a convex box, so a straight-line
move between two poses inside the box stays inside it. A refused command raises SafetyError with
the reason, and nothing reaches the driver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hardware.config_schema import require
from hardware.errors import SafetyError
from hardware.interfaces import Pusher
from hardware.types import PushCommand, PushResult, ToolPose


@dataclass(frozen=True)
class SafetyLimits:
    """Limits in the robot base frame: metres and m/s."""

    workspace_min: tuple[float, float, float]
    workspace_max: tuple[float, float, float]
    table_z: float
    table_clearance: float = 0.008
    max_speed: float = 0.1
    max_push_length: float = 0.1

    def __post_init__(self) -> None:
        for axis, lo, hi in zip("xyz", self.workspace_min, self.workspace_max, strict=True):
            require(lo < hi, "workspace_max", f"{axis} maximum {hi} is not above minimum {lo}")
        require(self.table_clearance >= 0, "table_clearance", "must be >= 0")
        require(self.max_speed > 0, "max_speed", "must be > 0")
        require(self.max_push_length > 0, "max_push_length", "must be > 0")
        require(
            self.floor_z < self.workspace_max[2],
            "table_clearance",
            "table_z + table_clearance leaves no room below workspace_max z",
        )

    @property
    def floor_z(self) -> float:
        """The lowest height the pusher tip may reach."""
        return self.table_z + self.table_clearance

    def pose_problem(self, pose: ToolPose) -> str | None:
        """Why `pose` is not allowed, or None."""
        if not all(math.isfinite(v) for v in pose.values()):
            return f"target pose {pose.values()} is not finite"
        for axis, value, lo, hi in zip(
            "xyz", pose.position, self.workspace_min, self.workspace_max, strict=True
        ):
            if not lo <= value <= hi:
                return f"target {axis} = {value:.4f} m is outside the workspace [{lo}, {hi}] m"
        if pose.z < self.floor_z:
            return (
                f"target z = {pose.z:.4f} m is below the table clearance "
                f"(table {self.table_z} m + {self.table_clearance} m)"
            )
        return None

    def speed_problem(self, speed: float) -> str | None:
        if not math.isfinite(speed) or speed <= 0:
            return f"speed {speed} m/s is not a positive number"
        if speed > self.max_speed:
            return f"speed {speed:.4f} m/s exceeds the maximum {self.max_speed} m/s"
        return None

    def push_problem(self, command: PushCommand) -> str | None:
        length = command.length
        if not math.isfinite(length) or length <= 0:
            return f"push length {length} m is not a positive number"
        if length > self.max_push_length:
            return f"push length {length:.4f} m exceeds the maximum {self.max_push_length} m"
        if not command.approach_z >= command.push_z:
            return f"approach height {command.approach_z} m is below the push height"
        for name, target, speed in command.segments():
            problem = self.pose_problem(target) or self.speed_problem(speed)
            if problem:
                return f"{name}: {problem}"
        return None


class SafePusher(Pusher):
    """Wraps any pusher; refuses out-of-limit commands before anything moves."""

    def __init__(self, inner: Pusher, limits: SafetyLimits) -> None:
        self.inner = inner
        self.limits = limits
        self.name = inner.name
        problem = limits.pose_problem(inner.home_pose) or limits.speed_problem(inner.travel_speed)
        if problem:
            raise SafetyError(f"{inner.name} home or travel speed not allowed: {problem}")

    def _refuse_if(self, problem: str | None) -> None:
        if problem:
            raise SafetyError(f"refused, nothing moved: {problem}")

    def move_to(self, pose: ToolPose, speed: float) -> None:
        self._refuse_if(self.limits.pose_problem(pose) or self.limits.speed_problem(speed))
        self.inner.move_to(pose, speed)

    def push(self, command: PushCommand) -> PushResult:
        self._refuse_if(self.limits.push_problem(command))
        return self.inner.push(command)

    def home(self) -> None:
        self.inner.home()  # home pose and travel speed were checked at construction

    # -- pass-through --
    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return self.inner.is_connected

    @property
    def home_pose(self) -> ToolPose:
        return self.inner.home_pose

    @property
    def travel_speed(self) -> float:
        return self.inner.travel_speed

    def tool_pose(self) -> ToolPose:
        return self.inner.tool_pose()

    def stop(self) -> None:
        self.inner.stop()

    def emergency_stop(self) -> None:
        self.inner.emergency_stop()

    def clear_emergency_stop(self) -> None:
        self.inner.clear_emergency_stop()

    @property
    def estopped(self) -> bool:
        return self.inner.estopped

    def clear_error(self) -> None:
        self.inner.clear_error()
