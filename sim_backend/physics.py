"""A pybullet world for quasi-static planar pushing of one extruded object by a spherical pusher.

The measured pybullet traps (see the guide) and how this module meets each of them:

* friction combines as a product: the object gets ``lateralFriction=1.0``; the floor carries
  mu_s and the pusher mu_c, so the effective coefficients are the asked ones;
* a teleported pusher has no velocity in the solver: every step sets its pose *and* velocity;
* a flat bottom makes 2-4 flickering floor contacts: the object stands on small support spheres
  (equal-area centres of its footprint) on a compliant floor, so the pressure distribution is a
  well-posed elastic one and does not depend on the world yaw;
* ``createCollisionShapeArray`` keeps 16 shapes: convex pieces + supports are kept within 16;
* OBJ files are cached by name: each piece gets a unique file name;
* ``getBasePositionAndOrientation`` is the CoM frame: poses are converted to the object frame;
* inertia is set with ``changeDynamics(localInertiaDiagonal=...)``.
"""

from __future__ import annotations

import math
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Point, Polygon

from hardware.errors import SimulationError
from sim_backend.bullet import p
from sim_backend.geometry import convex_split
from sim_backend.properties import ObjectProperties

MAX_COMPOUND_SHAPES = 16
PUSHER_MASS = 1.0
GRAVITY = 9.81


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


#: The paper's quasi-static setting: 6 mm/s, at pybullet's default 240 Hz.
REFERENCE_SETTINGS = SimSettings()
#: The dataset's setting. Faster pushes and coarser steps were measured to leave the reference by
#: more than 0.5 mm / 0.5° (docs/simulator.md), so the dataset uses the reference itself.
DATASET_SETTINGS = REFERENCE_SETTINGS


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


def support_centres(vertices: np.ndarray, count: int, samples: int = 60) -> np.ndarray:
    """`count` points inside the polygon, each the centre of an equal share of its area.

    Lloyd's k-means over a fine grid of interior points, initialised deterministically; a centre
    that falls outside a concave polygon is moved to its cluster's nearest interior sample.
    """
    poly = Polygon(vertices)
    xmin, ymin, xmax, ymax = poly.bounds
    step = max(xmax - xmin, ymax - ymin) / samples
    xs = np.arange(xmin + step / 2, xmax, step)
    ys = np.arange(ymin + step / 2, ymax, step)
    grid = np.array([(x, y) for y in ys for x in xs])
    inside = np.array([poly.contains(Point(q)) for q in grid])
    pts = grid[inside]
    order = np.argsort(np.arctan2(pts[:, 1] - pts[:, 1].mean(), pts[:, 0] - pts[:, 0].mean()))
    centres = pts[order[np.linspace(0, len(pts) - 1, count).astype(int)]].copy()
    centres = 0.5 * centres + 0.5 * pts.mean(axis=0)
    for _ in range(50):
        labels = np.argmin(((pts[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        new = np.array(
            [
                pts[labels == k].mean(axis=0) if np.any(labels == k) else centres[k]
                for k in range(count)
            ]
        )
        if np.allclose(new, centres, atol=1e-7):
            break
        centres = new
    for k in range(count):
        if not poly.contains(Point(centres[k])):
            members = pts[labels == k]
            centres[k] = members[np.argmin(((members - centres[k]) ** 2).sum(-1))]
    return centres


def prism_inertia(
    vertices: np.ndarray, mass: float, thickness: float, com: np.ndarray
) -> np.ndarray:
    """Diagonal inertia (Ixx, Iyy, Izz) of a uniform extruded polygon about a point `com`."""
    poly = Polygon(vertices)
    xmin, ymin, xmax, ymax = poly.bounds
    n = 80
    xs = np.linspace(xmin, xmax, n + 1)[:-1] + (xmax - xmin) / (2 * n)
    ys = np.linspace(ymin, ymax, n + 1)[:-1] + (ymax - ymin) / (2 * n)
    pts = np.array([(x, y) for y in ys for x in xs])
    pts = pts[np.array([poly.contains(Point(q)) for q in pts])] - com
    ixx = mass * (np.mean(pts[:, 1] ** 2) + thickness**2 / 12.0)
    iyy = mass * (np.mean(pts[:, 0] ** 2) + thickness**2 / 12.0)
    izz = mass * np.mean((pts**2).sum(axis=1))
    return np.array([ixx, iyy, izz])


@dataclass(frozen=True)
class PushOutcome:
    """One simulated push, world frame unless noted (m, rad)."""

    pose_before: np.ndarray
    pose_after: np.ndarray
    delta: np.ndarray  # object frame before the push
    pusher_start: np.ndarray
    pusher_end: np.ndarray
    com_before: np.ndarray
    com_after: np.ndarray


class PushWorld:
    """A pybullet DIRECT world with a floor, one object and a kinematic spherical pusher."""

    def __init__(self, settings: SimSettings = DATASET_SETTINGS) -> None:
        self.settings = settings
        self.client = p.connect(p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="pushbot-obj-")
        p.setGravity(0, 0, -GRAVITY, physicsClientId=self.client)
        p.setTimeStep(settings.time_step, physicsClientId=self.client)
        p.setPhysicsEngineParameter(
            numSolverIterations=settings.solver_iterations,
            enableConeFriction=int(settings.cone_friction),
            deterministicOverlappingPairs=1,
            physicsClientId=self.client,
        )
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.client)
        self.floor = p.createMultiBody(0, plane, physicsClientId=self.client)
        sphere = p.createCollisionShape(
            p.GEOM_SPHERE, radius=settings.pusher_radius, physicsClientId=self.client
        )
        self.pusher = p.createMultiBody(
            PUSHER_MASS,
            sphere,
            basePosition=self._park,
            physicsClientId=self.client,
        )
        self.body: int | None = None
        self.vertices: np.ndarray | None = None
        self.properties: ObjectProperties | None = None
        self._com_local = np.zeros(3)

    _park = (0.0, 0.0, 1.0)

    # -- object -------------------------------------------------------------------------------
    def load_object(self, vertices: np.ndarray, props: ObjectProperties) -> None:
        """Replace the object by the extruded polygon `vertices` with the given properties."""
        s = self.settings
        if self.body is not None:
            p.removeBody(self.body, physicsClientId=self.client)
        pieces = convex_split(vertices)
        n_support = min(s.support_points, MAX_COMPOUND_SHAPES - len(pieces))
        if n_support < 3:
            raise SimulationError(f"object needs {len(pieces)} convex pieces; at most 13 supported")
        supports = support_centres(vertices, n_support)
        lift = 2.0 * s.support_radius - s.support_sink
        types, radii, files, positions = [], [], [], []
        for piece in pieces:
            path = Path(self._tmp.name) / f"piece-{uuid.uuid4().hex}.obj"
            _write_prism_obj(path, piece, lift, lift + s.thickness)
            types.append(p.GEOM_MESH)
            radii.append(0.0)
            files.append(str(path))
            positions.append([0.0, 0.0, 0.0])
        for q in supports:
            types.append(p.GEOM_SPHERE)
            radii.append(s.support_radius)
            files.append("")
            positions.append([float(q[0]), float(q[1]), s.support_radius])
        shape = p.createCollisionShapeArray(
            shapeTypes=types,
            radii=radii,
            fileNames=files,
            meshScales=[[1, 1, 1]] * len(types),
            collisionFramePositions=positions,
            physicsClientId=self.client,
        )
        n_pieces = len(pieces)
        visual = p.createVisualShapeArray(
            shapeTypes=types[:n_pieces],
            fileNames=files[:n_pieces],
            meshScales=[[1, 1, 1]] * n_pieces,
            visualFramePositions=positions[:n_pieces],
            rgbaColors=[[0.85, 0.45, 0.2, 1.0]] * n_pieces,
            physicsClientId=self.client,
        )
        com = np.array([props.com_x, props.com_y])
        self._com_local = np.array([com[0], com[1], lift + s.thickness / 2.0])
        self.body = p.createMultiBody(
            baseMass=props.mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            baseInertialFramePosition=self._com_local.tolist(),
            baseInertialFrameOrientation=[0.0, 0.0, 0.0, 1.0],
            physicsClientId=self.client,
        )
        inertia = prism_inertia(vertices, props.mass, s.thickness, com)
        inertia[2] *= props.inertia_ratio
        # Soft floor contact: each support sinks `support_sink` under an equal share of the weight.
        stiffness = props.mass * GRAVITY / (n_support * max(s.support_sink, 1e-9))
        damping = 2.0 * math.sqrt(stiffness * props.mass / n_support)
        p.changeDynamics(
            self.body,
            -1,
            lateralFriction=1.0,
            localInertiaDiagonal=inertia.tolist(),
            linearDamping=0.0,
            angularDamping=0.0,
            physicsClientId=self.client,
        )
        floor_dynamics: dict[str, float] = {"lateralFriction": props.surface_friction}
        if s.support_sink > 0:
            floor_dynamics.update(contactStiffness=stiffness, contactDamping=damping)
        p.changeDynamics(self.floor, -1, **floor_dynamics, physicsClientId=self.client)
        p.changeDynamics(
            self.pusher, -1, lateralFriction=props.contact_friction, physicsClientId=self.client
        )
        self.vertices = np.asarray(vertices, dtype=float)
        self.properties = props

    def set_pose(self, pose: np.ndarray) -> None:
        """Place the object frame at world (x, y, θ), at rest, resting on the floor."""
        self._require_object()
        x, y, th = (float(v) for v in pose)
        com_xy = np.array([x, y]) + rotation(th) @ self._com_local[:2]
        quat = p.getQuaternionFromEuler([0.0, 0.0, th])
        p.resetBasePositionAndOrientation(
            self.body, [com_xy[0], com_xy[1], self._com_local[2]], quat, physicsClientId=self.client
        )
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def pose(self) -> np.ndarray:
        """World (x, y, θ) of the object frame (not the CoM frame pybullet reports)."""
        com, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        th = p.getEulerFromQuaternion(quat)[2]
        origin = np.array(com[:2]) - rotation(th) @ self._com_local[:2]
        return np.array([origin[0], origin[1], th])

    def com(self) -> np.ndarray:
        com, _ = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return np.array(com)

    # -- pushing ------------------------------------------------------------------------------
    def settle(self, duration: float | None = None) -> None:
        """Let the object come to rest with the pusher parked."""
        steps = int(
            round(
                (self.settings.settle_time if duration is None else duration)
                / self.settings.time_step
            )
        )
        self._park_pusher()
        for _ in range(steps):
            p.stepSimulation(physicsClientId=self.client)

    def push(
        self, contact: np.ndarray, inward_normal: np.ndarray, angle: float, length: float
    ) -> PushOutcome:
        """Push from object-frame `contact` at `angle` from the inward normal (CCW +), `length` m.

        The pusher starts `approach_gap` short of touching the contact point along the push line,
        moves at constant speed until it has travelled `length` beyond first contact, and is
        lifted away; the object then comes to rest before its pose is read.
        """
        self._require_object()
        s = self.settings
        if not -math.pi / 2 < angle < math.pi / 2:
            raise SimulationError(
                f"push angle {math.degrees(angle):.1f}° is not within ±90° of the normal"
            )
        pose0 = self.pose()
        com0 = self.com()
        r0 = rotation(pose0[2])
        n_obj = np.asarray(inward_normal, dtype=float)
        d_obj = rotation(angle) @ n_obj
        back = s.approach_gap / math.cos(angle)
        start_obj = np.asarray(contact) - n_obj * s.pusher_radius - d_obj * back
        start = pose0[:2] + r0 @ start_obj
        direction = r0 @ d_obj
        travel = length + back
        steps = max(1, int(round(travel / (s.push_speed * s.time_step))))
        height = 2.0 * s.support_radius - s.support_sink + s.thickness / 2.0
        velocity = direction * (travel / (steps * s.time_step))
        for k in range(steps):
            pos = start + direction * (travel * k / steps)
            p.resetBasePositionAndOrientation(
                self.pusher, [pos[0], pos[1], height], [0, 0, 0, 1], physicsClientId=self.client
            )
            p.resetBaseVelocity(
                self.pusher, [velocity[0], velocity[1], 0.0], [0, 0, 0], physicsClientId=self.client
            )
            # Cancel gravity on the pusher: a falling pusher rubs the object vertically and uses
            # up its friction cone, turning sticking pushes into sliding ones.
            p.applyExternalForce(
                self.pusher,
                -1,
                [0.0, 0.0, PUSHER_MASS * GRAVITY],
                [pos[0], pos[1], height],
                p.WORLD_FRAME,
                physicsClientId=self.client,
            )
            p.stepSimulation(physicsClientId=self.client)
        end = start + direction * travel
        self.settle(s.rest_time)
        pose1 = self.pose()
        if not np.all(np.isfinite(pose1)):
            raise SimulationError("the simulation diverged (non-finite object pose)")
        return PushOutcome(
            pose_before=pose0,
            pose_after=pose1,
            delta=relative_pose(pose0, pose1),
            pusher_start=start,
            pusher_end=end,
            com_before=com0,
            com_after=self.com(),
        )

    def _park_pusher(self) -> None:
        p.resetBasePositionAndOrientation(
            self.pusher, self._park, [0, 0, 0, 1], physicsClientId=self.client
        )
        p.resetBaseVelocity(self.pusher, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def _require_object(self) -> None:
        if self.body is None:
            raise SimulationError("no object loaded in the push world")

    def close(self) -> None:
        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
        self._tmp.cleanup()
        self.client = -1

    def __enter__(self) -> PushWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write_prism_obj(path: Path, polygon: np.ndarray, z0: float, z1: float) -> None:
    """Write a convex prism (polygon extruded from z0 to z1) as a Wavefront OBJ file."""
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for z in (z0, z1) for x, y in polygon]
    n = len(polygon)
    # Triangles only: pybullet's renderer reads just the first three vertices of a face.
    for i in range(1, n - 1):
        lines.append(f"f 1 {i + 2} {i + 1}")
        lines.append(f"f {n + 1} {n + i + 1} {n + i + 2}")
    for i in range(n):
        j = (i + 1) % n
        lines.append(f"f {i + 1} {j + 1} {n + j + 1}")
        lines.append(f"f {i + 1} {n + j + 1} {n + i + 1}")
    path.write_text("\n".join(lines) + "\n")
