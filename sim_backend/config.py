"""The simulated devices' configs (camera, pusher, their faults) and the scene, registered here.

The registry's `sim` camera and pusher live in the `scene` world. No pybullet here: loading a rig
file imports this module, and only building a simulated rig imports the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hardware.config import CameraConfig, PusherConfig
from hardware.config_schema import require
from hardware.registry import register_world
from hardware.types import transform
from sim_backend.properties import INERTIA_RATIO_RANGE, SUPPORTED_FRICTION, SUPPORTED_MASS_KG

#: The top-level section of the world the simulated devices share.
SCENE = "scene"


@dataclass(frozen=True)
class CameraFaults:
    """Injected camera faults (simulation): a hang after N frames, every Nth frame dropped."""

    timeout_after_frames: int | None = None
    drop_every: int | None = None

    def __post_init__(self) -> None:
        if self.timeout_after_frames is not None:
            require(self.timeout_after_frames >= 0, "timeout_after_frames", "must be >= 0")
        if self.drop_every is not None:
            require(self.drop_every >= 2, "drop_every", "must be >= 2 (1 would drop every frame)")


@dataclass(frozen=True)
class PusherFaults:
    """Injected arm faults (simulation): an error or an e-stop half-way along push number N."""

    error_at_push: int | None = None
    error_code: int = 31
    estop_at_push: int | None = None

    def __post_init__(self) -> None:
        for key in ("error_at_push", "estop_at_push"):
            value = getattr(self, key)
            require(value is None or value >= 1, key, "pushes are counted from 1")
        require(self.error_code >= 1, "error_code", "a controller error code is >= 1")


@CameraConfig.register_subclass(
    "sim", "sim_backend.sim_camera:SimDepthCamera.from_context", world=SCENE
)
@dataclass(frozen=True)
class SimCameraConfig(CameraConfig):
    """A rendered pinhole camera with RealSense-like intrinsics and a depth error model."""

    type: Literal["sim"] = "sim"
    fx: float = 615.0
    fy: float = 615.0
    cx: float | None = None  # default: image centre
    cy: float | None = None
    near: float = 0.07
    far: float = 3.0
    #: Depth noise std at 1 m (m); it grows with the square of the depth, as for stereo.
    depth_noise_at_1m: float = 0.0
    #: Fraction of pixels with no depth return.
    dropout: float = 0.0
    seed: int = 0
    #: Frames the stream captures at `fps` and keeps between reads, the oldest read first, as a
    #: RealSense pipeline queues them (0: every read renders the scene as it is now).
    frame_queue: int = 1
    faults: CameraFaults = field(default_factory=CameraFaults)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0 < self.fx <= 20 * self.width, "fx", "must be within (0, 20 x width] px")
        require(0 < self.fy <= 20 * self.height, "fy", "must be within (0, 20 x height] px")
        if self.cx is not None:
            require(0 <= self.cx < self.width, "cx", "must lie within the image")
        if self.cy is not None:
            require(0 <= self.cy < self.height, "cy", "must lie within the image")
        require(self.seed >= 0, "seed", "must be >= 0")
        require(0 <= self.frame_queue <= 16, "frame_queue", "must be within 0..16 frames")
        require(0 < self.near < self.far <= 100, "near", "must satisfy 0 < near < far <= 100 m")
        require(self.depth_noise_at_1m >= 0, "depth_noise_at_1m", "must be >= 0")
        require(0 <= self.dropout < 1, "dropout", "must be within [0, 1)")


@PusherConfig.register_subclass("sim", "sim_backend.sim_arm:SimArmPusher.from_context", world=SCENE)
@dataclass(frozen=True)
class SimPusherConfig(PusherConfig):
    """A pybullet xArm-like arm whose pusher tip moves the simulated object."""

    type: Literal["sim"] = "sim"
    #: Give up (unreachable) when IK leaves the tip this far from its target (m).
    ik_tolerance: float = 0.002
    #: Pace motions to the wall clock (for watching them live); otherwise as fast as it computes.
    realtime: bool = False
    faults: PusherFaults = field(default_factory=PusherFaults)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.ik_tolerance > 0, "ik_tolerance", "must be > 0")


#: The most further objects a scene holds (each gets its own colour).
MAX_OTHERS = 8
#: A further object may weigh at most this many times the pushed object: the table's contact
#: stiffness is set for the pushed object, so a heavier one sinks more (0.1 mm at equal mass).
OTHER_MASS_RATIO = 10.0


@dataclass(frozen=True)
class OtherObjectConfig:
    """A further object on the simulated table (clutter for perception, an obstacle to push
    into): a library shape or a polygon file, at a table pose (x, y m, yaw deg), uniform."""

    pose: tuple[float, float, float]
    shape: str | None = None
    #: A polygon file (as `scene.polygon`) instead of `shape`.
    polygon: str | None = None
    #: Its extrusion (m): at least 1 cm, so that its sides rise above the pushed object's tip
    #: stops and meet the pusher.
    height: float = 0.02
    mass: float = 0.2

    def __post_init__(self) -> None:
        require(self.shape is not None or self.polygon is not None, "shape",
                "missing: give a library shape (shape) or a polygon file (polygon)")  # fmt: skip
        require(self.shape is None or self.polygon is None, "polygon",
                "give either shape or polygon, not both")  # fmt: skip
        for key in ("shape", "polygon"):
            require(getattr(self, key) != "", key, "must not be empty")
        require(abs(self.pose[0]) <= 2 and abs(self.pose[1]) <= 2, "pose", "x, y within ±2 m")
        require(abs(self.pose[2]) <= 360, "pose", "yaw within ±360°")
        require(0.01 <= self.height <= 0.3, "height", "must be within 0.01..0.3 m")
        lo, hi = SUPPORTED_MASS_KG
        require(lo <= self.mass <= hi, "mass", f"must be within {lo:g}..{hi:g} kg")

    @property
    def source(self) -> str:
        """What it is, for messages: `shape 'name'` or `polygon 'file'`."""
        return f"shape {self.shape!r}" if self.shape is not None else f"polygon {self.polygon!r}"


#: How far the simulated table may be raised or lowered in the base frame (m), and tilted (°).
MAX_TABLE_OFFSET_M = 0.1
MAX_TABLE_TILT_DEG = 10.0


@dataclass(frozen=True)
class SimTableConfig:
    """Where the simulated table lies in the robot's base frame: its surface `z` (m) above the
    base's origin, tilted `tilt_deg` about a line through that point, rising towards
    `rise_towards_deg` (0: the base's +x, 90: +y). The physics stays on a flat table; the arm
    and the camera are posed so that in the base frame the table is raised and tilted (a table
    that is not where the rig config's `table_z` says). Default: the base frame's z = 0."""

    z: float = 0.0
    tilt_deg: float = 0.0
    rise_towards_deg: float = 0.0

    def __post_init__(self) -> None:
        most = MAX_TABLE_OFFSET_M
        require(abs(self.z) <= most, "z", f"must be within ±{most:g} m")
        require(0 <= self.tilt_deg <= MAX_TABLE_TILT_DEG, "tilt_deg",
                f"must be within 0..{MAX_TABLE_TILT_DEG:g}°")  # fmt: skip
        require(abs(self.rise_towards_deg) <= 180, "rise_towards_deg", "must be within ±180°")

    def T_base_world(self) -> np.ndarray | None:
        """The simulator's world (the flat table, z up) in the base frame; None where they are
        the same frame."""
        if self.z == 0.0 and self.tilt_deg == 0.0:
            return None
        tilt, towards = math.radians(self.tilt_deg), math.radians(self.rise_towards_deg)
        c, s = math.cos(towards), math.sin(towards)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        # about y by -tilt: the table rises along +x, then turned towards `rise_towards_deg`
        Ry = np.array([[math.cos(tilt), 0.0, -math.sin(tilt)], [0.0, 1.0, 0.0],
                       [math.sin(tilt), 0.0, math.cos(tilt)]])  # fmt: skip
        return transform(Rz @ Ry @ Rz.T, np.array([0.0, 0.0, self.z]))


@register_world(SCENE, "sim_backend.sim_scene:SimScene.for_rig")
@dataclass(frozen=True)
class SceneConfig:
    """The simulated table's object that the pushes act on: a library shape, or a polygon
    file's (a perceived object's twin, say), at a table pose (x, y m, yaw deg); and `others`,
    further objects on the same table."""

    shape: str = "rect_10x8"
    #: A polygon file (JSON/YAML, or `pushbot perceive`'s object.json) instead of `shape`.
    polygon: str | None = None
    pose: tuple[float, float, float] = (0.4, 0.0, 0.0)
    mass: float = 0.2
    surface_friction: float = 0.5
    contact_friction: float = 0.5
    #: The centre of mass in the shape's frame (m), and the inertia's ratio to a uniform plate's.
    com: tuple[float, float] = (0.0, 0.0)
    inertia_ratio: float = 1.0
    #: The object's height: the extrusion of its polygon (m; the library's shapes are 2 cm).
    height: float = 0.02
    #: Further objects on the table, dynamic too (none by default).
    others: tuple[OtherObjectConfig, ...] = ()
    #: Where the table lies in the base frame (default: flat, at z = 0).
    table: SimTableConfig = field(default_factory=SimTableConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "others", tuple(self.others))
        require(0.002 <= self.height <= 0.3, "height", "must be within 0.002..0.3 m")
        require(abs(self.pose[0]) <= 2 and abs(self.pose[1]) <= 2, "pose", "x, y within ±2 m")
        require(all(abs(c) <= 0.2 for c in self.com), "com", "x, y within ±0.2 m")
        r_lo, r_hi = INERTIA_RATIO_RANGE
        require(r_lo <= self.inertia_ratio <= r_hi, "inertia_ratio",
                f"must be within {r_lo:g}..{r_hi:g}")  # fmt: skip
        require(abs(self.pose[2]) <= 360, "pose", "yaw within ±360°")
        lo, hi = SUPPORTED_MASS_KG
        require(lo <= self.mass <= hi, "mass", f"must be within {lo:g}..{hi:g} kg")
        f_lo, f_hi = SUPPORTED_FRICTION
        for key in ("surface_friction", "contact_friction"):
            require(f_lo <= getattr(self, key) <= f_hi, key, f"must be within {f_lo:g}..{f_hi:g}")
        require(len(self.others) <= MAX_OTHERS, "others", f"at most {MAX_OTHERS} objects")
        for i, other in enumerate(self.others):
            require(isinstance(other, OtherObjectConfig), f"others[{i}]",
                    "expected an OtherObjectConfig")  # fmt: skip
            require(other.mass <= OTHER_MASS_RATIO * self.mass, f"others[{i}].mass",
                    f"{other.mass:g} kg is more than {OTHER_MASS_RATIO:g} x the pushed object's "
                    f"{self.mass:g} kg (scene.mass): the table's contact stiffness is set for "
                    "that object, so a heavier one would sink into the table")  # fmt: skip
