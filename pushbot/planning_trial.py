"""One planning trial: 12 prior pushes, the affordance map, then greedy pushes to the target.

The trial talks to a `Table`: something that shows the object (mask, pose) and pushes it. `SimTable`
is the fast stand-in used by the evaluation: the dataset's pybullet push physics with exact masks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hardware.errors import InvalidInputError, SimulationError
from hardware.topdown import MASK_SIZE, METRES_PER_PIXEL
from hardware.types import PushCommand, ToolPose
from pushbot.affordance import AffordancePredictor, make_actions
from pushbot.model_catalogue import PLANNERS
from pushbot.planner import (
    DEFAULT_CONFIG,
    AffordanceMap,
    PlannerConfig,
    PlannerKind,
    build_map,
    choose,
    costs,
    mask_contour,
    rotation,
    set_outcomes,
)
from pushbot.representation import centroid_displacement
from sim_backend.bullet import p
from sim_backend.geometry import perimeter_points, rasterize_polygon, transform_points
from sim_backend.physics import DATASET_SETTINGS, PushWorld, wrap_angle
from sim_backend.properties import ObjectProperties

PUSH_LENGTH_M = 0.03
#: The first look's search grid over the workspace (m).
SEARCH_STEP_M = 0.06
#: How far from its last position a tracked object is looked for before it counts as lost.
SEARCH_RADIUS_M = 0.15
#: A simulated object tilted more than this has tipped over.
MAX_TILT_DEG = 10.0


@dataclass(frozen=True)
class View:
    """What the table shows: a top-down mask centred on `centre` and the centroid pose."""

    mask: np.ndarray
    centre: tuple[float, float]
    pose: np.ndarray  # (x, y, θ) of the mask centroid, table frame


class Table(Protocol):
    def observe(self) -> View: ...

    def push(
        self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float
    ) -> None: ...


class SimTable:
    """The dataset's push physics with exact masks (perfect perception)."""

    def __init__(self, vertices: np.ndarray, props: ObjectProperties, pose: np.ndarray) -> None:
        self.vertices = np.asarray(vertices, dtype=float)
        self.props = props
        self.world = PushWorld(DATASET_SETTINGS)
        self.world.load_object(self.vertices, props)
        self.world.set_pose(np.asarray(pose, dtype=float))
        self.world.settle()

    def observe(self) -> View:
        pose = self.world.pose()
        centre = (float(pose[0]), float(pose[1]))
        mask = rasterize_polygon(
            transform_points(self.vertices, pose), METRES_PER_PIXEL, MASK_SIZE, centre
        )
        rows, cols = np.nonzero(mask)
        x = centre[0] + (cols.mean() + 0.5 - MASK_SIZE / 2) * METRES_PER_PIXEL
        y = centre[1] - (rows.mean() + 0.5 - MASK_SIZE / 2) * METRES_PER_PIXEL
        return View(mask, centre, np.array([x, y, pose[2]]))

    def push(self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float) -> None:
        pose = self.world.pose()
        R_back = rotation(-float(pose[2]))
        self.world.push(R_back @ (contact - pose[:2]), R_back @ normal, angle, length)
        tilt = self.tilt_deg()
        if tilt > MAX_TILT_DEG:
            raise SimulationError(
                f"the object tipped over ({tilt:.0f}° from flat): planar pushing no longer holds"
            )

    def tilt_deg(self) -> float:
        """How far the object's top is from facing up."""
        w = self.world
        _, quaternion = p.getBasePositionAndOrientation(w.body, physicsClientId=w.client)
        up = np.array(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)[:, 2]
        return math.degrees(math.acos(max(-1.0, min(1.0, float(up[2])))))

    def true_outcomes(self, amap: AffordanceMap, view: View) -> np.ndarray:
        """What each of the map's actions really does (the oracle): centroid motion in the
        object's axes and dθ, each pushed from rest on a copy of the object."""
        pose = self.world.pose()
        offset = rotation(-float(pose[2])) @ (view.pose[:2] - pose[:2])  # centroid, object frame
        outcomes = []
        with PushWorld(DATASET_SETTINGS) as world:
            world.load_object(self.vertices, self.props)
            for i in range(len(amap.angles)):
                out = world.push_from_rest(
                    0.0, amap.contacts[i] + offset, amap.normals[i], float(amap.angles[i]),
                    PUSH_LENGTH_M,
                )  # fmt: skip
                outcomes.append(out.delta)
        return centroid_displacement(np.asarray(outcomes), offset)

    def close(self) -> None:
        self.world.close()


@dataclass
class TrialResult:
    success: bool
    pushes: int
    accumulated_movement_m: float
    final_distance_m: float
    path: list[list[float]] = field(default_factory=list)  # (x, y, θ) after each push
    #: The planner's own push tipped the object over (a failure, not an excused trial).
    tipped: bool = False


@dataclass(frozen=True)
class PlannedPrior:
    """One prior push on the object as `view` shows it: a random contour point, a direction
    U(-60°, 60°) from the inward normal, 3 cm."""

    contact: np.ndarray
    normal: np.ndarray
    angle: float
    start: np.ndarray  # the pusher's path, table frame
    end: np.ndarray


def plan_prior(view: View, rng: np.random.Generator) -> PlannedPrior:
    polygon = mask_contour(view.mask, METRES_PER_PIXEL, view.centre)
    contact, normal = perimeter_points(polygon, rng.uniform(0, 1, 1))
    angle = math.radians(rng.uniform(-60.0, 60.0))
    actions = make_actions(contact, normal, np.array([angle]), PUSH_LENGTH_M)
    return PlannedPrior(contact[0], normal[0], angle, actions.starts[0], actions.ends[0])


def express_priors(
    records: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    reference: np.ndarray,
) -> dict[str, np.ndarray]:
    """(pose before, pusher start, pusher end, pose after) records, each re-expressed on the
    object as it is at pose `reference`: the predictor's priors (table axes)."""
    starts, ends, outcomes = [], [], []
    for before, start, end, after in records:
        turn = float(reference[2] - before[2])
        R = rotation(turn)
        starts.append(reference[:2] + R @ (start - before[:2]))
        ends.append(reference[:2] + R @ (end - before[:2]))
        outcomes.append([*(R @ (after[:2] - before[:2])), wrap_angle(float(after[2] - before[2]))])
    return {"starts": np.array(starts).reshape(-1, 2), "ends": np.array(ends).reshape(-1, 2),
            "outcomes": np.array(outcomes).reshape(-1, 3)}  # fmt: skip


def collect_priors(
    table: Table, rng: np.random.Generator, count: int = 12
) -> dict[str, np.ndarray]:
    """`count` prior pushes, expressed in the frame of the object as it is after the last one
    (the map's pose); "view" is that last view."""
    records = []
    for _ in range(count):
        before = table.observe()
        prior = plan_prior(before, rng)
        table.push(prior.contact, prior.normal, prior.angle, PUSH_LENGTH_M)
        after = table.observe()
        records.append((before.pose, prior.start, prior.end, after.pose))
    reference = table.observe()
    return {"view": reference, **express_priors(records, reference.pose)}


@dataclass(frozen=True)
class PlannedPush:
    """The next push: map action `index`, where it touches the object now and what the model
    expects (table axes now)."""

    index: int
    contact: np.ndarray
    normal: np.ndarray
    angle: float
    start: np.ndarray
    end: np.ndarray
    predicted: np.ndarray  # (dx, dy, dθ)
    predicted_std: np.ndarray
    cost: float


class Trial:
    """A planning trial from its priors, one push at a time (`plan`, then `execute`).

    `kind`: "proposed" (Eq. 6), "baseline" (its first term only), or "oracle": the proposed
    cost on the simulator's true outcome of every action (a `SimTable` only) with no
    uncertainty, the upper bound for any model. `update_priors` adds each executed push to the
    priors and refreshes the map (beyond the paper). `target` is a table position, or a
    function of the object's pose once the priors are done.
    """

    def __init__(
        self,
        table: Table,
        predictor: AffordancePredictor,
        priors: dict[str, Any],
        target: np.ndarray | Callable[[np.ndarray], np.ndarray],
        rng: np.random.Generator,
        kind: str = "proposed",
        config: PlannerConfig = DEFAULT_CONFIG,
        update_priors: bool = False,
    ) -> None:
        if kind not in PLANNERS:
            raise InvalidInputError(f"unknown planner {kind!r}; one of {', '.join(PLANNERS)}")
        self.table, self.predictor, self.rng = table, predictor, rng
        self.kind, self.config, self.update_priors = kind, config, update_priors
        self.view: View = priors["view"]
        self.map_view = self.view  # the view the map (and the predictor's mask) was made from
        self.centre = np.asarray(self.view.centre)
        # the predictor's frame is centred on the mask: shift everything by the mask's centre
        self.starts = priors["starts"] - self.centre
        self.ends = priors["ends"] - self.centre
        self.outcomes = priors["outcomes"]
        predictor.set_object(self.view.mask, METRES_PER_PIXEL, self.starts, self.ends,
                             self.outcomes)  # fmt: skip
        self.amap = build_map(predictor, self.view.mask, METRES_PER_PIXEL, self.view.centre,
                              self.view.pose, config)  # fmt: skip
        if kind == "oracle":
            if not isinstance(table, SimTable):
                raise InvalidInputError("the oracle planner needs the simulator's table")
            set_outcomes(amap := self.amap, table.true_outcomes(amap, self.view),
                         np.zeros_like(amap.mean), config)  # fmt: skip
        self.cost_kind: PlannerKind = "baseline" if kind == "baseline" else "proposed"
        self.pose = self.view.pose
        self.target = np.asarray(target(self.pose) if callable(target) else target, dtype=float)
        self.steps, self.moved, self.tipped = 0, 0.0, False
        self.path: list[list[float]] = []
        self.last_costs = np.zeros(len(self.amap.angles))

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.pose[:2] - self.target))

    @property
    def success(self) -> bool:
        return self.distance < self.config.threshold_m and not self.tipped

    @property
    def done(self) -> bool:
        return self.success or self.tipped or self.steps >= self.config.max_steps

    def costs(self) -> np.ndarray:
        """Every map action's cost now (Eq. 6, or the baseline's first term)."""
        return costs(self.amap, self.pose, self.target, self.cost_kind, self.config)

    def plan(self) -> PlannedPush:
        """The next push; its costs over the whole map stay in `last_costs` (for the UI)."""
        self.last_costs = self.costs()
        index = choose(self.amap, self.pose, self.target, self.rng, self.cost_kind, self.config,
                       self.last_costs)  # fmt: skip
        contact, normal, angle = self.amap.world(index, self.pose)
        actions = make_actions(contact[None], normal[None], np.array([angle]), PUSH_LENGTH_M)
        R = rotation(float(self.pose[2]))
        mean, std = self.amap.mean[index], self.amap.std[index]
        return PlannedPush(index, contact, normal, angle, actions.starts[0], actions.ends[0],
                           np.r_[R @ mean[:2], mean[2]], np.r_[np.abs(R) @ std[:2], std[2]],
                           float(self.last_costs[index]))  # fmt: skip

    def execute(self, planned: PlannedPush) -> np.ndarray:
        """Push, look, and return the new pose. A push that tips the object fails the trial."""
        if self.done:
            raise InvalidInputError("the trial is over: nothing more to push")
        try:
            self.table.push(planned.contact, planned.normal, planned.angle, PUSH_LENGTH_M)
        except SimulationError:  # tipped by the planner's push: the trial fails
            self.tipped = True
            self.steps = self.config.max_steps
            raise
        self.view = self.table.observe()
        new = self.view.pose
        self.moved += float(np.linalg.norm(new[:2] - self.pose[:2]))
        turn = wrap_angle(float(new[2] - self.pose[2]))
        if self.update_priors and self.kind != "oracle":
            # the executed action, relative to the object, is the map's action `index`; its
            # outcome turned into the map's axes
            back = rotation(self.amap.theta - float(self.pose[2]))
            self.starts = np.vstack([self.starts, self.amap.starts[planned.index]])
            self.ends = np.vstack([self.ends, self.amap.ends[planned.index]])
            self.outcomes = np.vstack([self.outcomes, [*(back @ (new[:2] - self.pose[:2])), turn]])
            self.predictor.set_object(self.map_view.mask, METRES_PER_PIXEL, self.starts,
                                      self.ends, self.outcomes)  # fmt: skip
            set_outcomes(self.amap, *self.predictor.predict(self.amap.starts, self.amap.ends),
                         self.config, table_axes=True)  # fmt: skip
        self.pose = np.array([new[0], new[1], self.pose[2] + turn])
        self.steps += 1
        self.path.append([float(v) for v in self.pose])
        return self.pose

    def result(self) -> TrialResult:
        pushes = self.steps if self.success else self.config.max_steps
        return TrialResult(self.success, pushes, self.moved, self.distance, self.path,
                           tipped=self.tipped)  # fmt: skip


def run_trial(
    table: Table,
    predictor: AffordancePredictor,
    target: np.ndarray | Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    kind: str = "proposed",
    config: PlannerConfig = DEFAULT_CONFIG,
    update_priors: bool = False,
) -> TrialResult:
    """Priors, the map, then push until within `threshold_m` of `target` or `max_steps` pushes
    (see `Trial` for the arguments)."""
    if kind not in PLANNERS:
        raise InvalidInputError(f"unknown planner {kind!r}; one of {', '.join(PLANNERS)}")
    trial = Trial(table, predictor, collect_priors(table, rng), target, rng, kind, config,
                  update_priors)  # fmt: skip
    while not trial.done:
        try:
            trial.execute(trial.plan())
        except SimulationError:
            break
    return trial.result()


class RigTable:
    """A rig's camera and pusher as a `Table`: every push through the safety layer, every pose
    from perception (the same code drives the stand-ins and a real robot).

    Before each look the arm takes the camera over the object's last position; pushes are the
    push primitive at `push_height` above the fitted table plane.
    """

    def __init__(
        self,
        rig: Any,
        push_height: float = 0.012,
        approach_height: float = 0.06,
        speed: float = 0.02,
        look_height: float = 0.25,
    ) -> None:
        from calibration.perception import PerceptionConfig
        from calibration.tracking import RotationTracker
        from pushbot.rig import mount_transform

        self.rig = rig
        limits = rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        # up to 15 cm: the pusher tip itself, in view below the camera, is higher
        self.perception = PerceptionConfig((x0, x1, y0, y1), max_height=0.15)
        self.tracker = RotationTracker()
        self.mount = mount_transform(rig.config)
        self.push_height, self.approach_height = push_height, approach_height
        self.speed, self.look_height = speed, look_height
        self.T_world_table: np.ndarray | None = None
        #: The θ frame the tracker is in: the session whose reference it continues, if any.
        self.frame: str | None = None
        self.last_frame: Any = None  # the Frame and Perception of the latest look
        self.last_perception: Any = None
        self.last_xy = np.array(rig.pusher.home_pose.position[:2]) + self.mount[:2, 3]

    def _look_pose(self) -> ToolPose:
        """A tool pose whose camera looks straight down at the last known object position."""
        limits = self.rig.config.safety
        x, y = self.last_xy - self.mount[:2, 3]
        x = float(np.clip(x, limits.workspace_min[0], limits.workspace_max[0]))
        y = float(np.clip(y, limits.workspace_min[1], limits.workspace_max[1]))
        return ToolPose.pointing_down(x, y, limits.table_z + self.look_height)

    def observe(self) -> View:
        """The object as the camera sees it from above its last position. Where it is not (the
        first look, or it moved), the workspace is searched: a 6 cm grid, nearest first (within
        15 cm once tracked), until the object is wholly in view."""
        try:
            return self._observe()
        except InvalidInputError:
            pass
        limits = self.rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        grid = np.stack(
            np.meshgrid(
                np.arange(x0, x1 + 1e-9, SEARCH_STEP_M), np.arange(y0, y1 + 1e-9, SEARCH_STEP_M)
            ),
            -1,
        ).reshape(-1, 2)
        start = self.last_xy.copy()
        distance = np.linalg.norm(grid - start, axis=1)
        if self.tracker.theta is not None:  # tracked so far: it cannot have gone far
            grid, distance = grid[distance < SEARCH_RADIUS_M], distance[distance < SEARCH_RADIUS_M]
        spots = grid[np.argsort(distance)]
        last: Exception | None = None
        for spot in spots:
            self.last_xy = np.asarray(spot, dtype=float)  # the camera over this table point
            try:
                return self._observe()
            except InvalidInputError as exc:
                last = exc
        raise InvalidInputError(f"could not find the object in the workspace ({last})")

    def _observe(self) -> View:
        from calibration.perception import perceive

        pusher = self.rig.pusher
        pusher.move_to(self._look_pose(), pusher.travel_speed)
        frame = self.rig.camera.read()
        result = perceive(frame.depth, frame.intrinsics, frame.T_base_camera, self.perception,
                          self.T_world_table)  # fmt: skip
        self.T_world_table = result.T_world_table
        self.last_frame, self.last_perception = frame, result
        theta = self.tracker.update(result.mask_topdown, float(result.pose[2]))
        self.last_xy = result.pose[:2].copy()
        pose = np.array([result.pose[0], result.pose[1], theta])
        return View(result.mask_topdown, result.centre, pose)

    def push(self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float) -> None:
        actions = make_actions(contact[None], normal[None], np.array([angle]), length)
        T = self.T_world_table if self.T_world_table is not None else np.eye(4)

        def base(xy: np.ndarray) -> np.ndarray:
            return (T @ np.array([xy[0], xy[1], 0.0, 1.0]))[:3]

        start, end = base(actions.starts[0]), base(actions.ends[0])
        table_z = float(T[2, 3])
        command = PushCommand(
            start=(float(start[0]), float(start[1])),
            end=(float(end[0]), float(end[1])),
            push_z=table_z + self.push_height,
            approach_z=table_z + self.approach_height,
            speed=self.speed,
            travel_speed=self.rig.pusher.travel_speed,
        )
        self.rig.pusher.push(command)
