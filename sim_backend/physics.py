"""A pybullet world for quasi-static planar pushing of one extruded object by a spherical pusher.

The measured pybullet traps (see the guide) and how this module meets each of them:

* friction combines as a product: the object gets ``lateralFriction=1.0``; the floor carries
  mu_s and the pusher mu_c, so the effective coefficients are the asked ones;
* a teleported pusher has no velocity in the solver (and even with its velocity set each step
  its contact slid where it should stick): the pusher is dragged by a fixed constraint;
* a flat bottom makes 2-4 flickering floor contacts: the object stands on small support spheres
  (its hull's corners and equal-area centres, `sim_backend.supports`) on a stiff compliant
  floor, so the pressure distribution is a well-posed elastic one and the object rests flat
  wherever its CoM is drawn;
* ``createCollisionShapeArray`` keeps 16 shapes: the convex pieces are the objects of one OBJ
  file, which pybullet loads as one compound of convex hulls, so any number of pieces fits;
* OBJ files are cached by name: each piece gets a unique file name;
* ``getBasePositionAndOrientation`` is the CoM frame: poses are converted to the object frame;
* inertia is set with ``changeDynamics(localInertiaDiagonal=...)``, together with the mass:
  for a maximal-coordinates body pybullet otherwise resets the mass to 0 (NaN poses follow).

The object is a maximal-coordinates rigid body: 2.5x cheaper per contact than a multibody, with
the same outcomes (measured).
"""

from __future__ import annotations

import math
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Point, Polygon

from sim_backend.bullet import p
from sim_backend.errors import SimulationError
from sim_backend.geometry import convex_split, pusher_path
from sim_backend.planar import (
    DATASET_SETTINGS,
    TIPPED_RAD,
    SimSettings,
    relative_pose,
    rotation,
    wrap_angle,
)
from sim_backend.properties import ObjectProperties
from sim_backend.supports import carries, hull_corners, support_layout

PUSHER_MASS = 1.0
PUSHER_MAX_FORCE = 50.0
PUSHER_PARK = (10.0, 10.0)
#: pybullet pads every convex mesh by this much (measured: contact 1 mm before the face).
MESH_MARGIN = 0.001
GRAVITY = 9.81
#: Contacts of the object further apart than this are left out of the solver (m).
CONTACT_PROCESSING_M = 0.0005
#: The tilt is read every this many solver steps during a push (about 33 ms at 240 Hz).
TILT_EVERY = 8
#: The pushed object's colour.
OBJECT_RGBA = (0.85, 0.45, 0.2, 1.0)
#: A further object's collision sides start this far above the pushed object's tip stops (m).
SIDE_CLEARANCE = 0.001


def tip_stops(
    vertices: np.ndarray, reach: float, size: float = 0.001, tolerance: float = 0.0015
) -> list[np.ndarray]:
    """Square feet (side `size` before pybullet's margin pads them) at the corners of the
    footprint's convex hull grown by `reach`, simplified within `tolerance`."""
    hull = Polygon(vertices).convex_hull.buffer(reach, join_style="mitre").simplify(tolerance)
    half = size / 2
    square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    return [c + square for c in np.asarray(hull.exterior.coords)[:-1]]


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
    #: The largest angle between the object's up axis and the vertical during the push (rad).
    max_tilt: float = 0.0
    #: The object's pose (x, y, θ) during the push, every `TILT_EVERY` steps, when asked for.
    path: np.ndarray | None = None

    @property
    def tipped(self) -> bool:
        """Tilted past `TIPPED_RAD`: the push left the planar problem."""
        return self.max_tilt > TIPPED_RAD

    def rotated(self, yaw: float) -> PushOutcome:
        """The same push with the whole world turned by `yaw` about the origin."""
        return self.placed(np.array([0.0, 0.0, yaw]))

    def placed(self, frame: np.ndarray) -> PushOutcome:
        """The same push with the whole world moved by the planar pose `frame` (x, y, yaw): what
        happened about the origin happens about (x, y), turned by yaw."""
        yaw, shift = float(frame[2]), np.asarray(frame[:2], dtype=float)
        r = rotation(yaw)

        def pose(v: np.ndarray) -> np.ndarray:
            return np.array([*(r @ v[:2] + shift), wrap_angle(v[2] + yaw)])

        def point(v: np.ndarray) -> np.ndarray:
            return np.array([*(r @ v[:2] + shift), *v[2:]])

        return PushOutcome(
            pose_before=pose(self.pose_before),
            pose_after=pose(self.pose_after),
            delta=self.delta,
            pusher_start=point(self.pusher_start),
            pusher_end=point(self.pusher_end),
            com_before=point(self.com_before),
            com_after=point(self.com_after),
            max_tilt=self.max_tilt,
            path=None if self.path is None else np.array([pose(v) for v in self.path]),
        )


def place_body(
    client: int, body: int, com_local: np.ndarray, pose: np.ndarray, sink: float = 0.0
) -> None:
    """Put a body's object frame (its CoM at `com_local` in it) at world (x, y, θ), at rest,
    its frame's origin `sink` below the floor (0: its supports just touch it)."""
    x, y, th = (float(v) for v in pose)
    com_xy = np.array([x, y]) + rotation(th) @ com_local[:2]
    quat = p.getQuaternionFromEuler([0.0, 0.0, th])
    z = com_local[2] if sink == 0.0 else com_local[2] - sink
    p.resetBasePositionAndOrientation(body, [com_xy[0], com_xy[1], z], quat, physicsClientId=client)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=client)


def body_pose(client: int, body: int, com_local: np.ndarray) -> np.ndarray:
    """World (x, y, θ) of a body's object frame: pybullet reports its CoM frame, which sits at
    `com_local` in the object frame."""
    com, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    th = p.getEulerFromQuaternion(quat)[2]
    origin = np.array(com[:2]) - rotation(th) @ com_local[:2]
    return np.array([origin[0], origin[1], th])


@dataclass(frozen=True)
class OtherObject:
    """A further object in a push world (`PushWorld.add_other_object`): one dynamic body."""

    client: int
    body: int
    #: The centre of mass in the object frame (the footprint's centroid, half-way up).
    com_local: np.ndarray
    #: The footprint in the object frame (m).
    vertices: np.ndarray
    #: How far its supports sink into the floor at rest (m).
    sink: float

    def set_pose(self, pose: np.ndarray) -> None:
        """Place its object frame at world (x, y, θ), at rest on the floor."""
        place_body(self.client, self.body, self.com_local, pose, self.sink)

    def pose(self) -> np.ndarray:
        """World (x, y, θ) of its object frame (not the CoM frame pybullet reports)."""
        return body_pose(self.client, self.body, self.com_local)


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
        self.pusher = self._create_pusher()
        self.body: int | None = None
        self.vertices: np.ndarray | None = None
        self.properties: ObjectProperties | None = None
        self._com_local = np.zeros(3)
        #: The support spheres' (x, y) in the object frame (set by `load_object`).
        self.supports: np.ndarray = np.zeros((0, 2))

    def _create_pusher(self) -> int:
        """A dynamic sphere; each push drags it along the push line with a fixed constraint."""
        s, c = self.settings, self.client
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=s.pusher_radius, physicsClientId=c)
        return p.createMultiBody(PUSHER_MASS, sphere, basePosition=self._park, physicsClientId=c)

    @property
    def _park(self) -> tuple[float, float, float]:
        """Resting on the floor, far from any object (a free pusher above it would fall on it)."""
        return (PUSHER_PARK[0], PUSHER_PARK[1], self.settings.pusher_radius)

    @property
    def push_height(self) -> float:
        """Height of the pusher centre: mid-way up the object's side."""
        s = self.settings
        return 2.0 * s.support_radius - s.support_sink + s.thickness / 2.0

    def pusher_position(self) -> np.ndarray:
        """World (x, y) of the pusher centre."""
        position, _ = p.getBasePositionAndOrientation(self.pusher, physicsClientId=self.client)
        return np.array(position[:2])

    # -- object -------------------------------------------------------------------------------
    def load_object(self, vertices: np.ndarray, props: ObjectProperties) -> None:
        """Replace the object by the extruded polygon `vertices` with the given properties."""
        s = self.settings
        if self.body is not None:
            p.removeBody(self.body, physicsClientId=self.client)
        com = np.array([props.com_x, props.com_y])
        supports = support_layout(vertices, s.support_layout)
        if s.support_layout == "hull_corners" and not carries(supports, (com[0], com[1])):
            raise SimulationError(
                f"the centre of mass ({com[0] * 1e3:.1f}, {com[1] * 1e3:.1f}) mm lies outside "
                "the hull of the object's supports: it would not rest flat (keep it inside "
                "the footprint's convex hull, a few mm from its rim)"
            )
        ratio = props.inertia_ratio if s.solver_inertia_ratio is None else s.solver_inertia_ratio
        self.body, self._com_local = self._create_prism(
            vertices, props.mass, com, ratio, s.thickness, OBJECT_RGBA,
            feet=self._tip_stop_span(), side_bottom=None, supports=supports,
        )  # fmt: skip
        self.supports = supports
        # Soft floor contact: each support sinks `support_sink` under an equal share of the weight.
        n_support = len(supports)
        units = self._load_units(vertices, n_support)
        stiffness = props.mass * GRAVITY / (units * max(s.support_sink, 1e-9))
        damping = 2.0 * math.sqrt(stiffness * props.mass / n_support)
        floor_dynamics: dict[str, float] = {"lateralFriction": props.surface_friction}
        if s.support_sink > 0:
            floor_dynamics.update(contactStiffness=stiffness, contactDamping=damping)
        p.changeDynamics(self.floor, -1, **floor_dynamics, physicsClientId=self.client)
        p.changeDynamics(
            self.pusher,
            -1,
            lateralFriction=props.contact_friction,
            physicsClientId=self.client,
        )
        self.vertices = np.asarray(vertices, dtype=float)
        self.properties = props

    def add_other_object(
        self, vertices: np.ndarray, mass: float, height: float, rgba: tuple[float, ...]
    ) -> OtherObject:
        """Add a further dynamic object (an uniform extruded polygon `height` m tall, its centre
        of mass at the footprint's centroid) that the pushed object and the pusher can push; it
        is parked at the origin: place it with `OtherObject.set_pose`. Load the pushed object
        first: the table's contact stiffness and friction are set for it.

        It stands on support spheres as the pushed object does and gets the same friction (1.0:
        the table's coefficient is the floor's, so between two objects it is 1.0). It has no tip
        stops, and its sides collide only from above the pushed object's tip stops (and just
        below the pusher's lowest point) upwards: the stops, 15 mm outside the pushed object's
        footprint, pass under it instead of striking it before the faces meet (its visual shape
        is the whole extrusion).
        """
        self._require_object()
        assert self.properties is not None
        s = self.settings
        # each support sinks in proportion to its share of the weight (the floor's stiffness is
        # set for the pushed object's): place it there, at rest
        supports = support_layout(vertices, s.support_layout)
        share = (mass / self._load_units(vertices, len(supports))) / (
            self.properties.mass / self._load_units(self.vertices, len(self.supports))
        )
        sink = s.support_sink * share
        feet = self._tip_stop_span()
        bottom = None if feet is None else feet[1] + 2.0 * MESH_MARGIN + SIDE_CLEARANCE + sink
        top = 2.0 * s.support_radius - s.support_sink + height
        if bottom is not None and bottom > top - 0.002:
            raise SimulationError(
                f"an object {height * 1000:.1f} mm tall is too low to push: its sides collide "
                f"from {bottom * 1000:.1f} mm up, above its tip stops"
            )
        centroid = Polygon(vertices).centroid
        com = np.array([centroid.x, centroid.y])
        body, com_local = self._create_prism(
            vertices, mass, com, 1.0, height, rgba, feet=None, side_bottom=bottom,
            supports=supports,
        )  # fmt: skip
        other = OtherObject(self.client, body, com_local, np.asarray(vertices, dtype=float), sink)
        other.set_pose(np.zeros(3))
        return other

    def _tip_stop_span(self) -> tuple[float, float] | None:
        """The z range of the tip stops' feet in the object's frame (before pybullet's margin
        pads them), or None without tip stops."""
        s = self.settings
        if s.tip_stop_gap is None:
            return None
        z0 = s.tip_stop_gap + MESH_MARGIN  # feet clear of the floor at rest (margin included)
        # and 1 mm below the pusher's lowest point (both padded by the margin)
        z1 = max(z0 + 1e-4, min(z0 + 0.001, self.push_height - s.pusher_radius - 0.002))
        return z0, z1

    def _create_prism(
        self,
        vertices: np.ndarray,
        mass: float,
        com: np.ndarray,
        inertia_ratio: float,
        thickness: float,
        rgba: tuple[float, ...],
        feet: tuple[float, float] | None,
        side_bottom: float | None,
        supports: np.ndarray,
    ) -> tuple[int, np.ndarray]:
        """A dynamic body: the polygon extruded `thickness` on support spheres (the exact convex
        split, padded back by pybullet's margin), with tip-stop feet over the z range `feet`
        (None: none) and the collision sides starting at `side_bottom` (None: at the bottom;
        the visual shape is always the whole extrusion), standing on spheres at `supports`.
        Returns the body and its centre of mass in the object frame."""
        s = self.settings
        pieces = convex_split(vertices)
        n_support = len(supports)
        lift = 2.0 * s.support_radius - s.support_sink
        # Every convex piece is one object of a single OBJ file, which pybullet loads as one
        # compound of convex hulls: no limit on the pieces (a shape array keeps only 16 shapes).
        collision_path = Path(self._tmp.name) / f"pieces-{uuid.uuid4().hex}.obj"
        side0 = lift if side_bottom is None else max(lift, side_bottom)
        prisms = [(q, side0, lift + thickness) for q in collision_pieces(vertices)]
        if feet is not None:
            prisms += [(foot, *feet) for foot in tip_stops(vertices, s.tip_stop_reach)]
        _write_prisms_obj(collision_path, prisms)
        visual_path = Path(self._tmp.name) / f"visual-{uuid.uuid4().hex}.obj"
        _write_prisms_obj(visual_path, [(q, lift, lift + thickness) for q in pieces])
        types = [p.GEOM_MESH] + [p.GEOM_SPHERE] * n_support
        radii = [0.0] + [s.support_radius] * n_support
        files = [str(collision_path)] + [""] * n_support
        positions = [[0.0, 0.0, 0.0]] + [
            [float(q[0]), float(q[1]), s.support_radius + raise_]
            for q, raise_ in zip(supports, self._raises(vertices, len(supports)), strict=True)
        ]
        shape = p.createCollisionShapeArray(
            shapeTypes=types,
            radii=radii,
            fileNames=files,
            meshScales=[[1, 1, 1]] * len(types),
            collisionFramePositions=positions,
            physicsClientId=self.client,
        )
        visual = p.createVisualShape(
            p.GEOM_MESH,
            fileName=str(visual_path),
            meshScale=[1, 1, 1],
            rgbaColor=list(rgba),
            physicsClientId=self.client,
        )
        com_local = np.array([com[0], com[1], lift + thickness / 2.0])
        body = p.createMultiBody(
            baseMass=mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            baseInertialFramePosition=com_local.tolist(),
            baseInertialFrameOrientation=[0.0, 0.0, 0.0, 1.0],
            useMaximalCoordinates=1,
            physicsClientId=self.client,
        )
        inertia = prism_inertia(vertices, mass, thickness, com)
        inertia[2] *= inertia_ratio
        p.changeDynamics(
            body,
            -1,
            lateralFriction=1.0,
            mass=mass,
            localInertiaDiagonal=inertia.tolist(),
            linearDamping=0.0,
            angularDamping=0.0,
            # contacts further apart than this are not the solver's: the tip stops, 2 mm clear of
            # the floor, cost nothing until they near it (same outcomes, measured; 1.7x faster)
            contactProcessingThreshold=CONTACT_PROCESSING_M,
            physicsClientId=self.client,
        )
        return body, com_local

    def _corners(self, vertices: np.ndarray) -> int:
        """How many of the supports (the first ones) stand at the hull's corners."""
        if self.settings.support_layout != "hull_corners":
            return 0
        return len(hull_corners(vertices))

    def _load_units(self, vertices: np.ndarray, count: int) -> float:
        """The supports' shares of the weight at rest, in interior supports' shares."""
        return count - (1.0 - self.settings.corner_load) * self._corners(vertices)

    def _raises(self, vertices: np.ndarray, count: int) -> list[float]:
        """How far above the others each support stands: the corners by (1 - corner_load) of
        the sink, so that they carry `corner_load` of an interior support's share at rest."""
        corner = (1.0 - self.settings.corner_load) * self.settings.support_sink
        n = self._corners(vertices)
        return [corner if k < n else 0.0 for k in range(count)]

    def set_pose(self, pose: np.ndarray) -> None:
        """Place the object frame at world (x, y, θ), at rest, resting on the floor."""
        self._require_object()
        place_body(self.client, self.body, self._com_local, pose)

    def pose(self) -> np.ndarray:
        """World (x, y, θ) of the object frame (not the CoM frame pybullet reports)."""
        return body_pose(self.client, self.body, self._com_local)

    def up_z(self) -> float:
        """The vertical component of the object's up axis (1 when flat)."""
        _, q = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        x, y = q[0], q[1]
        return 1.0 - 2.0 * (x * x + y * y)

    def tilt(self) -> float:
        """The angle between the object's up axis and the vertical now (rad)."""
        return _tilt(self.up_z())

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
        self, contact: np.ndarray, inward_normal: np.ndarray, angle: float, length: float,
        record_path: bool = False,
    ) -> PushOutcome:  # fmt: skip
        """Push from object-frame `contact` at `angle` from the inward normal (CCW +), `length` m.

        The pusher starts `approach_gap` short of touching the contact point along the push line,
        moves at constant speed until it has travelled `length` beyond first contact, and is
        parked away; the object then comes to rest before its pose is read. `record_path`: keep
        the object's pose every `TILT_EVERY` steps of the push (`PushOutcome.path`).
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
        start_obj, _ = pusher_path(contact, n_obj, angle, length, s.pusher_radius, s.approach_gap)
        start = pose0[:2] + r0 @ start_obj
        direction = r0 @ d_obj
        travel = length + back
        steps = max(1, int(round(travel / (s.push_speed * s.time_step))))
        # A fixed constraint drags the dynamic pusher along the push line, so its velocity is the
        # solver's own and the contact carries friction. (A sphere teleported each step, even
        # with its velocity set, slid over the object where it should stick: mu_c 0.1 and 1 gave
        # one result; a velocity-driven prismatic joint lagged and converged worse with speed.)
        c, height = self.client, self.push_height
        self._place_pusher((start[0], start[1], height))
        drive = p.createConstraint(
            self.pusher,
            -1,
            -1,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            [start[0], start[1], height],
            physicsClientId=c,
        )
        up_z = 1.0  # the lowest z component of the object's up axis seen
        path = [pose0] if record_path else None
        for k in range(1, steps + 1):
            target = start + direction * (travel * k / steps)
            p.changeConstraint(
                drive,
                [target[0], target[1], height],
                maxForce=PUSHER_MAX_FORCE,
                physicsClientId=c,
            )
            p.stepSimulation(physicsClientId=c)
            if k % TILT_EVERY == 0:
                up_z = min(up_z, self.up_z())
                if path is not None:
                    path.append(self.pose())
        p.removeConstraint(drive, physicsClientId=c)
        end = self.pusher_position()
        self.settle(s.rest_time)
        up_z = min(up_z, self.up_z())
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
            max_tilt=_tilt(up_z),
            path=None if path is None else np.array([*path, pose1]),
        )

    def push_from_rest(
        self,
        yaw: float,
        contact: np.ndarray,
        inward_normal: np.ndarray,
        angle: float,
        length: float,
        record_path: bool = False,
    ) -> PushOutcome:
        """Reset the object at the origin with world yaw `yaw`, let it settle, and push it.

        pybullet's floor friction is anisotropic with a 90° period: the same object-frame push
        at another world yaw differed by up to 1.8 mm / 3.1° (docs/simulator.md). So the push is
        simulated at yaw 0 and the outcome turned to `yaw`, which makes it exactly independent
        of the world yaw (the anisotropy stays, as one fixed bias in the object frame).
        """
        self.set_pose(np.zeros(3))
        self.settle()
        return self.push(contact, inward_normal, angle, length, record_path).rotated(yaw)

    def push_where_it_lies(
        self, contact: np.ndarray, inward_normal: np.ndarray, angle: float, length: float,
        record_path: bool = False,
    ) -> PushOutcome:  # fmt: skip
        """Push the object from where it lies as the dataset pushes it: from rest at the world
        origin and yaw 0, the outcome moved back to its pose. The outcome then depends on the
        object-frame push alone, never on the world pose or on earlier pushes (pybullet's floor
        friction has a 90° period in the world yaw: docs/simulator.md); the object ends as the
        push left it, moved back by its pose.
        """
        pose0 = self.pose()
        out = self.push_from_rest(0.0, contact, inward_normal, angle, length, record_path)
        self._move_body(pose0)
        return out.placed(pose0)

    def _move_body(self, frame: np.ndarray) -> None:
        """Move the object as it lies (height and tilt kept, at rest) by the planar `frame`."""
        c = self.client
        position, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        xy = rotation(float(frame[2])) @ np.array(position[:2]) + np.asarray(frame[:2])
        turn = p.getQuaternionFromEuler([0.0, 0.0, float(frame[2])])
        _, turned = p.multiplyTransforms([0, 0, 0], turn, [0, 0, 0], quat)
        p.resetBasePositionAndOrientation(self.body, [xy[0], xy[1], position[2]], turned,
                                          physicsClientId=c)  # fmt: skip
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)

    def _park_pusher(self) -> None:
        self._place_pusher(self._park)

    def _place_pusher(self, position: tuple[float, float, float]) -> None:
        """Teleport the pusher there, at rest."""
        c = self.client
        p.resetBasePositionAndOrientation(self.pusher, position, [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(self.pusher, [0, 0, 0], [0, 0, 0], physicsClientId=c)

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


def collision_pieces(vertices: np.ndarray, margin: float = MESH_MARGIN) -> list[np.ndarray]:
    """Convex pieces of the polygon shrunk by pybullet's mesh collision margin, which pads each
    piece back out: their padded union is the polygon (corners rounded by `margin`). Parts of the
    polygon thinner than twice the margin are kept unshrunk (then up to `margin` too large)."""
    inner = Polygon(vertices).buffer(-margin, join_style="mitre")
    parts = [g for g in getattr(inner, "geoms", [inner]) if not g.is_empty]
    if not parts or sum(g.area for g in parts) < 0.5 * Polygon(vertices).area:
        return convex_split(vertices)
    pieces: list[np.ndarray] = []
    for part in parts:
        ring = np.asarray(part.simplify(1e-6).exterior.coords)[:-1]
        pieces += convex_split(ring if Polygon(ring).exterior.is_ccw else ring[::-1])
    return pieces


def _tilt(up_z: float) -> float:
    """The angle from the vertical of an axis whose vertical component is `up_z` (rad)."""
    return math.acos(max(-1.0, min(1.0, up_z)))


def _write_prisms_obj(path: Path, prisms: list[tuple[np.ndarray, float, float]]) -> None:
    """Write convex prisms (polygon, z0, z1: the polygon extruded from z0 to z1) as the objects
    of one Wavefront OBJ file: pybullet makes one convex hull of each object."""
    lines: list[str] = []
    first = 1  # OBJ vertex indices count from 1 across the whole file
    for k, (polygon, z0, z1) in enumerate(prisms):
        lines.append(f"o piece{k}")
        lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for z in (z0, z1) for x, y in polygon]
        n = len(polygon)
        # Triangles only: pybullet's renderer reads just the first three vertices of a face.
        for i in range(1, n - 1):
            lines.append(f"f {first} {first + i + 1} {first + i}")
            lines.append(f"f {first + n} {first + n + i} {first + n + i + 1}")
        for i in range(n):
            j = (i + 1) % n
            lines.append(f"f {first + i} {first + j} {first + n + j}")
            lines.append(f"f {first + i} {first + n + j} {first + n + i}")
        first += 2 * n
    path.write_text("\n".join(lines) + "\n")
