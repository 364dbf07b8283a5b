"""One planning trial: 12 prior pushes, the affordance map, then greedy pushes to the target.

The trial talks to a `Table`: something that shows the object (mask, pose) and pushes it: a
`RigTable` (a rig's camera and safety-wrapped pusher) or a `SimTable` (the evaluation's pybullet
physics with exact masks). This module imports neither, nor pybullet.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from calibration.outline import mask_contour
from hardware.errors import InvalidInputError
from pushbot.errors import PathBlockedError
from pushbot.model.affordance import make_actions
from pushbot.model.catalogue import PLANNERS
from pushbot.model.predictors import Predictor
from pushbot.planning.planner import (
    DEFAULT_CONFIG,
    AffordanceMap,
    PlannerConfig,
    PlannerKind,
    build_map,
    choose,
    costs,
    rotate_std,
    rotation,
    set_outcomes,
)
from pushbot_base.topdown import METRES_PER_PIXEL
from sim_backend.errors import SimulationError
from sim_backend.geometry import perimeter_points
from sim_backend.planar import wrap_angle

PUSH_LENGTH_M = 0.03


@dataclass(frozen=True)
class View:
    """What the table shows: a top-down mask centred on `centre` and the centroid pose."""

    mask: np.ndarray
    centre: tuple[float, float]
    pose: np.ndarray  # (x, y, θ) of the mask centroid, table frame


class Table(Protocol):
    """Shows the object and pushes it (table frame)."""

    def observe(self) -> View: ...

    def push(
        self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float
    ) -> None: ...


@runtime_checkable
class OracleTable(Table, Protocol):
    """A table that knows the true outcome of every action (the simulator's)."""

    def true_outcomes(self, amap: AffordanceMap, view: View) -> np.ndarray: ...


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


def plan_prior(
    view: View,
    rng: np.random.Generator,
    keep_within: tuple[Any, Any] | None = None,
    blocked: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> PlannedPrior:
    """A random prior push. With `keep_within` ((x0, y0), (x1, y1), table frame), a push whose
    direction would carry the object's far side out of that box is drawn again (up to 50
    times): inside the box the draw is the paper's, near its edge the pushes turn inward, so a
    session does not push the object out of the camera's and the arm's reach. A push that
    `blocked(starts, ends)` says would hit another object is drawn again too; 50 such draws in
    a row are refused (`PathBlockedError`), before anything moves."""
    polygon = mask_contour(view.mask, METRES_PER_PIXEL, view.centre)
    radius = float(np.linalg.norm(polygon - view.pose[:2], axis=1).max()) if keep_within else 0.0
    for _ in range(50):
        contact, normal = perimeter_points(polygon, rng.uniform(0, 1, 1))
        angle = math.radians(rng.uniform(-60.0, 60.0))
        actions = make_actions(contact, normal, np.array([angle]), PUSH_LENGTH_M)
        if keep_within is not None and not _keeps_within(view.pose[:2], actions, radius,
                                                         keep_within):  # fmt: skip
            continue
        if blocked is None or not blocked(actions.starts, actions.ends)[0]:
            break
    else:
        if blocked is not None and blocked(actions.starts, actions.ends)[0]:
            raise PathBlockedError(
                "none of 50 prior pushes drawn keeps clear of the other objects on the table: "
                "move them apart"
            )
    return PlannedPrior(contact[0], normal[0], angle, actions.starts[0], actions.ends[0])


def _keeps_within(centroid: np.ndarray, actions: Any, radius: float, box: tuple[Any, Any]) -> bool:
    """Whether moving the object by the push (at most its length, along it) keeps all of it in
    `box`, or at least brings it nearer the box's centre."""
    lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
    step = actions.ends[0] - actions.starts[0]
    step = PUSH_LENGTH_M * step / max(float(np.linalg.norm(step)), 1e-12)
    after = centroid + step
    if np.all(after - radius >= lo) and np.all(after + radius <= hi):
        return True
    middle = (lo + hi) / 2
    return bool(np.linalg.norm(after - middle) < np.linalg.norm(centroid - middle) - 1e-3)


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
        predictor: Predictor,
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
        self._identified = predictor.identified()
        if kind == "oracle":
            if not isinstance(table, OracleTable):
                raise InvalidInputError("the oracle planner needs the simulator's table")
            set_outcomes(amap := self.amap, table.true_outcomes(amap, self.view),
                         np.zeros_like(amap.mean), config)  # fmt: skip
        self.cost_kind: PlannerKind = "baseline" if kind == "baseline" else "proposed"
        self.pose = self.view.pose
        self.target = np.asarray(target(self.pose) if callable(target) else target, dtype=float)
        self.steps, self.moved, self.tipped = 0, 0.0, False
        self.path: list[list[float]] = []
        self.last_costs = np.zeros(len(self.amap.angles))

    def mechanics(self) -> dict[str, Any] | None:
        """The mechanics the predictor identified from the priors (None when it identifies none):
        the pressure centre where it is on the object now (table frame) with its std, μ_c and
        the limit surface's c (m), each with its std."""
        found = self._identified
        if found is None:
            return None
        # the predictor's frame is the map view's, shifted by its mask centre
        at_map = np.asarray(found["pressure_centre_m"]) + self.centre - self.map_view.pose[:2]
        on_object = rotation(-self.amap.theta) @ at_map
        now = self.pose[:2] + rotation(float(self.pose[2])) @ on_object
        std = np.asarray(found["pressure_centre_std_m"])
        turn = rotation(float(self.pose[2]) - self.amap.theta)
        return {**found, "pressure_centre_m": [float(v) for v in now],
                "pressure_centre_std_m": [float(v) for v in rotate_std(std, turn)]}  # fmt: skip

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
        """The next push; its costs over the whole map stay in `last_costs` (for the UI). A
        table that knows of other objects (`blocked(starts, ends)`) has the pushes that would
        hit them left out; none left is refused (`PathBlockedError`)."""
        self.last_costs = self.costs()
        blocked = getattr(self.table, "blocked", None)
        if blocked is not None:
            starts, ends = self.amap.world_paths(self.pose)
            hits = blocked(starts, ends)
            if hits.all():
                raise PathBlockedError(
                    "every push of the map would hit another object on the table: move the "
                    "objects apart"
                )
            self.last_costs = np.where(hits, np.inf, self.last_costs)
        index = choose(self.amap, self.pose, self.target, self.rng, self.cost_kind, self.config,
                       self.last_costs)  # fmt: skip
        contact, normal, angle = self.amap.world(index, self.pose)
        actions = make_actions(contact[None], normal[None], np.array([angle]), PUSH_LENGTH_M)
        R = rotation(float(self.pose[2]))
        mean, std = self.amap.mean[index], self.amap.std[index]
        return PlannedPush(index, contact, normal, angle, actions.starts[0], actions.ends[0],
                           np.r_[R @ mean[:2], mean[2]], np.r_[rotate_std(std[:2], R), std[2]],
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
            self._identified = self.predictor.identified()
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
    predictor: Predictor,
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
