"""The rig configuration (`configs/*.yaml`): camera, pusher, safety limits and the sim scene.

Drivers are chosen by each section's `type:`; every section is validated into a dataclass when
the file is loaded, and a mistake names the file, the key and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from hardware.config_schema import build, read_yaml, require
from hardware.errors import ConfigError
from hardware.safety import SafetyLimits
from hardware.types import ToolPose, rpy_matrix, transform


@dataclass(frozen=True)
class PoseConfig:
    """A rigid transform: translation in metres, fixed-axis roll, pitch, yaw in degrees."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        require(all(abs(v) <= 5.0 for v in self.xyz), "xyz", "must be within ±5 m")
        require(all(abs(v) <= 360.0 for v in self.rpy_deg), "rpy_deg", "must be within ±360°")

    def matrix(self) -> np.ndarray:
        roll, pitch, yaw = (math.radians(v) for v in self.rpy_deg)
        return transform(rpy_matrix(roll, pitch, yaw), np.array(self.xyz))


@dataclass(frozen=True)
class HomeConfig:
    """The pusher's home: tip position (m) pointing down, with a yaw (degrees)."""

    xyz: tuple[float, float, float]
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        require(abs(self.yaw_deg) <= 180.0, "yaw_deg", "must be within ±180°")

    def pose(self) -> ToolPose:
        return ToolPose.pointing_down(*self.xyz, yaw=math.radians(self.yaw_deg))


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


@dataclass(frozen=True)
class CameraConfig:
    """Shared by every camera: resolution, rate, and where it is mounted."""

    width: int = 640
    height: int = 480
    fps: int = 30
    timeout_s: float = 1.0
    #: `arm`: T_mount_camera is T_tool_camera (eye in hand); `fixed`: it is T_base_camera.
    mount: Literal["arm", "fixed"] = "arm"
    T_mount_camera: PoseConfig = field(default_factory=PoseConfig)
    #: A hand-eye calibration file (relative to the config) that replaces T_mount_camera.
    handeye: str = ""

    def __post_init__(self) -> None:
        require(16 <= self.width <= 4096, "width", "must be within 16..4096 pixels")
        require(16 <= self.height <= 4096, "height", "must be within 16..4096 pixels")
        require(1 <= self.fps <= 300, "fps", "must be within 1..300")
        require(0.001 <= self.timeout_s <= 60, "timeout_s", "must be within 0.001..60 s")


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
        require(0 < self.near < self.far <= 100, "near", "must satisfy 0 < near < far <= 100 m")
        require(self.depth_noise_at_1m >= 0, "depth_noise_at_1m", "must be >= 0")
        require(0 <= self.dropout < 1, "dropout", "must be within [0, 1)")


@dataclass(frozen=True)
class RealSenseConfig(CameraConfig):
    """An Intel RealSense D400 through pyrealsense2; empty `serial` takes the only device."""

    type: Literal["realsense"] = "realsense"
    serial: str = ""


@dataclass(frozen=True)
class PusherConfig:
    """Shared by every pusher: home pose, free-motion speed, pusher length."""

    home: HomeConfig
    travel_speed: float = 0.05
    #: Distance from the arm's flange to the pusher tip's centre, along the tool axis (m).
    tool_length: float = 0.12

    def __post_init__(self) -> None:
        require(self.travel_speed > 0, "travel_speed", "must be > 0")
        require(0 <= self.tool_length <= 0.5, "tool_length", "must be within 0..0.5 m")


@dataclass(frozen=True)
class SimPusherConfig(PusherConfig):
    """A pybullet xArm-like arm whose pusher tip moves the simulated object."""

    type: Literal["sim"] = "sim"
    #: The pusher sphere's radius (m).
    tip_radius: float = 0.00475
    #: Give up (unreachable) when IK leaves the tip this far from its target (m).
    ik_tolerance: float = 0.002
    #: Pace motions to the wall clock (for watching them live); otherwise as fast as it computes.
    realtime: bool = False
    faults: PusherFaults = field(default_factory=PusherFaults)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0.001 <= self.tip_radius <= 0.05, "tip_radius", "must be within 1..50 mm")
        require(self.ik_tolerance > 0, "ik_tolerance", "must be > 0")


@dataclass(frozen=True)
class XArmConfig(PusherConfig):
    """A UFACTORY xArm 5 (Lite) through xarm-python-sdk."""

    type: Literal["xarm"] = "xarm"
    ip: str = ""
    acceleration: float = 0.5  # m/s^2
    #: A motion may take this long beyond its length / speed before it counts as stuck.
    motion_timeout_s: float = 10.0
    #: Also set the controller's reduced-mode TCP boundary and speed cap from `safety`.
    controller_limits: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        require(bool(self.ip), "ip", "the arm's IP address is required")
        require(self.acceleration > 0, "acceleration", "must be > 0")
        require(self.motion_timeout_s > 0, "motion_timeout_s", "must be > 0")


@dataclass(frozen=True)
class SceneConfig:
    """The simulated table's one object: a library shape at a table pose (x, y m, yaw deg)."""

    shape: str = "rect_10x8"
    pose: tuple[float, float, float] = (0.4, 0.0, 0.0)
    mass: float = 0.2
    surface_friction: float = 0.5
    contact_friction: float = 0.5
    #: The centre of mass in the shape's frame (m), and the inertia's ratio to a uniform plate's.
    com: tuple[float, float] = (0.0, 0.0)
    inertia_ratio: float = 1.0

    def __post_init__(self) -> None:
        require(abs(self.pose[0]) <= 2 and abs(self.pose[1]) <= 2, "pose", "x, y within ±2 m")
        require(all(abs(c) <= 0.2 for c in self.com), "com", "x, y within ±0.2 m")
        require(0.01 <= self.inertia_ratio <= 100, "inertia_ratio", "must be within 0.01..100")
        require(abs(self.pose[2]) <= 360, "pose", "yaw within ±360°")
        require(0.01 <= self.mass <= 10.0, "mass", "must be within 0.01..10 kg")
        for key in ("surface_friction", "contact_friction"):
            require(0.01 <= getattr(self, key) <= 2.0, key, "must be within 0.01..2")


CAMERA_TYPES: dict[str, type[CameraConfig]] = {"sim": SimCameraConfig, "realsense": RealSenseConfig}
PUSHER_TYPES: dict[str, type[PusherConfig]] = {"sim": SimPusherConfig, "xarm": XArmConfig}


@dataclass(frozen=True)
class RigConfig:
    """A whole rig: camera + pusher + safety limits (+ scene when anything is simulated)."""

    camera: CameraConfig
    pusher: PusherConfig
    safety: SafetyLimits
    scene: SceneConfig | None
    source: Path

    @property
    def simulated(self) -> bool:
        return isinstance(self.camera, SimCameraConfig) or isinstance(self.pusher, SimPusherConfig)


SECTIONS = ("camera", "pusher", "safety", "scene")


def load_rig_config(path: Path) -> RigConfig:
    """Read and validate a rig YAML file."""
    path = Path(path)
    data = read_yaml(path)
    for key in data:
        if key not in SECTIONS:
            raise ConfigError(f"{path}: unknown section {key!r} (expected {', '.join(SECTIONS)})")
    for key in ("camera", "pusher", "safety"):
        if key not in data:
            raise ConfigError(f"{path}: {key}: missing section")
    camera = build(
        _typed(CAMERA_TYPES, data["camera"], path, "camera"), data["camera"], f"{path}: camera"
    )
    pusher = build(
        _typed(PUSHER_TYPES, data["pusher"], path, "pusher"), data["pusher"], f"{path}: pusher"
    )
    safety = build(SafetyLimits, data["safety"], f"{path}: safety")
    scene = build(SceneConfig, data["scene"], f"{path}: scene") if "scene" in data else None
    rig = RigConfig(camera, pusher, safety, scene, path)
    sim_camera, sim_pusher = (
        isinstance(camera, SimCameraConfig),
        isinstance(pusher, SimPusherConfig),
    )
    if sim_camera != sim_pusher:
        raise ConfigError(
            f"{path}: camera.type {camera.type!r} with pusher.type {pusher.type!r}: a rig is "
            "either all simulated or all real"
        )
    if rig.simulated and scene is None:
        raise ConfigError(f"{path}: scene: missing section (needed by the simulated devices)")
    problem = safety.pose_problem(pusher.home.pose())
    if problem:
        raise ConfigError(f"{path}: pusher.home: {problem}")
    problem = safety.speed_problem(pusher.travel_speed)
    if problem:
        raise ConfigError(f"{path}: pusher.travel_speed: {problem}")
    return rig


def _typed(registry: dict[str, type], section: object, path: Path, name: str) -> type:
    if not isinstance(section, dict):
        raise ConfigError(f"{path}: {name}: expected a mapping")
    kind = section.get("type")
    if not isinstance(kind, str) or kind not in registry:
        raise ConfigError(
            f"{path}: {name}.type: {kind!r} is not one of {', '.join(sorted(registry))}"
        )
    return registry[kind]
