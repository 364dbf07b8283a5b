"""The simulated rig's world: a table, the object, any further objects and an xArm-like arm in
one pybullet client.

The world frame is the table's, its surface at z = 0, and the robot's base frame too unless
`scene.table` raises or tilts the table in the base frame (`T_world_base`: the arm and the
camera are posed through it, the physics stays flat). The push physics are
the dataset's (`PushWorld`): the object, its support spheres and the spherical pusher tip. The
further objects (`scene.others`) are dynamic bodies of the same construction, which the object
and the pusher push. The arm is kinematic (IK + reset joint states) and collides with nothing;
its tip drives the pusher sphere through a constraint, so the tip's contact carries the solver's
friction.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from shapely.affinity import rotate, translate
from shapely.geometry import Polygon

from hardware.errors import ConfigError, InvalidInputError
from sim_backend.bullet import p
from sim_backend.config import MAX_OTHERS, SceneConfig
from sim_backend.errors import SimulationError
from sim_backend.physics import OtherObject, PushWorld
from sim_backend.planar import DATASET_SETTINGS, SimSettings
from sim_backend.properties import ObjectProperties
from sim_backend.shapes import Shape, get_shape, load_polygon_file

TABLE_RGBA = (0.55, 0.5, 0.45, 1.0)
#: The further objects' colours, in order: far from the table's grey-brown, the object's orange
#: (`physics.OBJECT_RGBA`) and one another.
OTHER_RGBA = (
    (0.15, 0.35, 0.9, 1.0),  # blue
    (0.15, 0.75, 0.25, 1.0),  # green
    (0.75, 0.2, 0.85, 1.0),  # violet
    (0.95, 0.9, 0.1, 1.0),  # yellow
    (0.1, 0.85, 0.85, 1.0),  # cyan
    (0.6, 0.05, 0.1, 1.0),  # dark red
    (1.0, 0.55, 0.75, 1.0),  # pink
    (0.1, 0.1, 0.45, 1.0),  # navy
)
assert len(OTHER_RGBA) >= MAX_OTHERS
#: Footprints that share more than this area overlap (m²; touching ones do not).
OVERLAP_M2 = 1e-8


class SimScene:
    """One pybullet world shared by the simulated camera and pusher; calls hold `lock`."""

    def __init__(self, scene: SceneConfig, settings: SimSettings = DATASET_SETTINGS) -> None:
        shape = _scene_shape(scene.polygon, scene.shape, "scene")
        other_shapes = [
            _scene_shape(o.polygon, o.shape, f"scene.others[{i}]")
            for i, o in enumerate(scene.others)
        ]
        _refuse_overlaps(scene, shape, other_shapes)
        self.config = scene
        T_base_world = scene.table.T_base_world()
        #: The base frame in the world (None: the same frame), and its inverse.
        self.T_world_base = None if T_base_world is None else np.linalg.inv(T_base_world)
        self.T_base_world = T_base_world
        self.lock = threading.RLock()
        self.world = PushWorld(replace(settings, thickness=scene.height))
        self.client = self.world.client
        self.time = 0.0
        #: Called after every step (the camera's stream captures its frames so).
        self.step_listeners: list[Callable[[], None]] = []
        props = ObjectProperties(
            mass=scene.mass,
            com_x=scene.com[0],
            com_y=scene.com[1],
            inertia_ratio=scene.inertia_ratio,
            contact_friction=scene.contact_friction,
            surface_friction=scene.surface_friction,
        )
        self.world.load_object(shape.vertices, props)
        x, y, yaw_deg = scene.pose
        self.world.set_pose(np.array([x, y, math.radians(yaw_deg)]))
        #: The further objects' bodies, in the order of `scene.others`.
        self.others: list[OtherObject] = []
        for i, (other, other_shape) in enumerate(zip(scene.others, other_shapes, strict=True)):
            try:
                body = self.world.add_other_object(
                    other_shape.vertices, other.mass, other.height, OTHER_RGBA[i]
                )
            except SimulationError as exc:
                self.world.close()
                raise ConfigError(f"scene.others[{i}].height: {exc}") from None
            body.set_pose(_table_pose(other.pose))
            self.others.append(body)
        self.world.settle()
        self._add_table()

    @classmethod
    def for_rig(cls, scene: SceneConfig, rig: Any) -> SimScene:
        """The registry's world factory: the pusher sphere as large as the rig's pusher tip."""
        return cls(scene, replace(DATASET_SETTINGS, pusher_radius=rig.pusher.tip_radius))

    def _add_table(self) -> None:
        """Colour the floor plane as a table (pybullet draws it as a checkerboard by default)."""
        p.changeVisualShape(
            self.world.floor, -1, rgbaColor=TABLE_RGBA, textureUniqueId=-1,
            physicsClientId=self.client,
        )  # fmt: skip

    def world_from_base(self, T_base_x: np.ndarray) -> np.ndarray:
        """A pose in the base frame as one in the world (`T_world_x`)."""
        return T_base_x if self.T_world_base is None else self.T_world_base @ T_base_x

    def base_from_world(self, T_world_x: np.ndarray) -> np.ndarray:
        """A pose in the world as one in the base frame (`T_base_x`)."""
        return T_world_x if self.T_base_world is None else self.T_base_world @ T_world_x

    @property
    def time_step(self) -> float:
        return self.world.settings.time_step

    def step(self) -> None:
        with self.lock:
            p.stepSimulation(physicsClientId=self.client)
            self.time += self.time_step
            for listener in self.step_listeners:
                listener()

    def snapshot(self) -> list[tuple]:
        """Every body's pose, velocity and joint angles (cheap: for a frame captured now and
        rendered later)."""
        c, out = self.client, []
        with self.lock:
            for i in range(p.getNumBodies(physicsClientId=c)):
                body = p.getBodyUniqueId(i, physicsClientId=c)
                joints = range(p.getNumJoints(body, physicsClientId=c))
                out.append((
                    body,
                    p.getBasePositionAndOrientation(body, physicsClientId=c),
                    p.getBaseVelocity(body, physicsClientId=c),
                    [p.getJointState(body, j, physicsClientId=c)[:2] for j in joints],
                ))  # fmt: skip
        return out

    def restore(self, snapshot: list[tuple]) -> None:
        """Put every body back as `snapshot` has it (no step: contacts are left alone)."""
        c = self.client
        with self.lock:
            for body, (position, orientation), (linear, angular), joints in snapshot:
                p.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=c)
                p.resetBaseVelocity(body, linear, angular, physicsClientId=c)
                for j, (angle, speed) in enumerate(joints):
                    p.resetJointState(body, j, angle, speed, physicsClientId=c)

    def object_pose(self) -> np.ndarray:
        """The object's table pose (x, y, θ)."""
        with self.lock:
            return self.world.pose()

    def other_poses(self) -> list[np.ndarray]:
        """Each further object's table pose (x, y, θ) in the frame of its polygon (not the CoM
        frame pybullet reports), in the order of `scene.others`."""
        with self.lock:
            return [other.pose() for other in self.others]

    def place_object(self, pose: np.ndarray) -> None:
        """Put the object at table pose (x, y, θ), at rest (a resumed session: where it was).
        Unlike `PushWorld.settle`, the pusher stays with the arm."""
        with self.lock:
            self.world.set_pose(np.asarray(pose, dtype=float))
            for _ in range(int(round(self.world.settings.settle_time / self.time_step))):
                self.step()

    def close(self) -> None:
        with self.lock:
            self.world.close()


def _scene_shape(polygon: str | None, shape: str | None, key: str) -> Shape:
    """The footprint a scene entry names (`key`: its place in the config, for the message)."""
    try:
        return load_polygon_file(polygon) if polygon else get_shape(str(shape))
    except InvalidInputError as exc:
        raise ConfigError(f"{key}.{'polygon' if polygon else 'shape'}: {exc}") from None


def _table_pose(pose: tuple[float, float, float]) -> np.ndarray:
    """A config's (x m, y m, yaw deg) as a table pose (x, y, θ rad)."""
    x, y, yaw_deg = pose
    return np.array([x, y, math.radians(yaw_deg)])


def _footprint(shape: Shape, pose: tuple[float, float, float]) -> Polygon:
    """The shape's outline on the table at a config's pose."""
    placed = rotate(Polygon(shape.vertices), pose[2], origin=(0, 0), use_radians=False)
    return translate(placed, pose[0], pose[1])


def _refuse_overlaps(scene: SceneConfig, shape: Shape, other_shapes: list[Shape]) -> None:
    """A ConfigError naming both entries when two footprints overlap as configured."""
    source = f"polygon {scene.polygon!r}" if scene.polygon else f"shape {scene.shape!r}"
    placed = [(f"the object (scene.{source})", _footprint(shape, scene.pose))]
    for i, (other, other_shape) in enumerate(zip(scene.others, other_shapes, strict=True)):
        name = f"scene.others[{i}] ({other.source} at {list(other.pose)})"
        footprint = _footprint(other_shape, other.pose)
        for earlier_name, earlier in placed:
            area = footprint.intersection(earlier).area
            if area > OVERLAP_M2:
                raise ConfigError(
                    f"scene.others[{i}].pose: {name} overlaps {earlier_name} by "
                    f"{area * 1e4:.1f} cm² on the table: move one of them"
                )
        placed.append((name, footprint))
