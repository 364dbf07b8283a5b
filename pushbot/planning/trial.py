"""One planning trial: 12 prior pushes, the affordance map, then pushes to the target: greedy
(the paper's) or planned a few pushes ahead (`lookahead`). A target is a position (x, y) or a
pose (x, y, θ); θ is the object's heading as it is tracked (table frame).

The trial talks to a `Table`: something that shows the object (mask, pose) and pushes it: a
`RigTable` (a rig's camera and safety-wrapped pusher) or a `SimTable` (the evaluation's pybullet
physics with exact masks). This module imports neither, nor pybullet.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from calibration.outline import mask_contour
from hardware.errors import InvalidInputError
from pushbot.errors import PathBlockedError, UnreachableTargetError
from pushbot.model.affordance import make_actions
from pushbot.model.catalogue import PLANNERS
from pushbot.model.predictors import Predictor
from pushbot.planning.clearance import ClearanceMap
from pushbot.planning.detour import DetourMap
from pushbot.planning.lookahead import DEFAULT_LOOKAHEAD, Lookahead, LookaheadConfig, PushSequence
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
from sim_backend.errors import ObstacleContactError, SimulationError
from sim_backend.geometry import perimeter_points
from sim_backend.planar import wrap_angle

PUSH_LENGTH_M = 0.03
#: How often the lookahead searches again when the exact obstacle check refuses its first push.
MAX_REPLANS = 8
#: The obstacle check turns the object by the predicted turn and this many of its std.
TURN_STDS = 2.0
#: How many of the best first pushes the exact obstacle check tests at a time.
REPLAN_BATCH = 12


def refuse_unreachable(
    target: np.ndarray, ring: np.ndarray, workspace: Any, others: list[np.ndarray]
) -> None:
    """Refuse (`UnreachableTargetError`) a target where the object (`ring`: its outline about
    its centroid, object axes) would not fit inside `workspace` ((x0, y0), (x1, y1); None: no
    limit) or would overlap one of `others` (footprints): at the target's heading, or for a
    position target at every heading (36 tried)."""
    from shapely.geometry import Point, Polygon
    from shapely.ops import unary_union

    headings = [float(target[2])] if len(target) == 3 else np.radians(np.arange(0, 360, 10))
    lo, hi = (None, None) if workspace is None else (np.asarray(workspace[0], float),
                                                       np.asarray(workspace[1], float))  # fmt: skip
    blocking = unary_union([Polygon(o) for o in others if len(o) >= 3]) if others else None
    where = f"({target[0]:.3f}, {target[1]:.3f}) m"
    if blocking is not None and blocking.contains(Point(*target[:2])):
        raise UnreachableTargetError(f"the target {where} is on another object: choose a "
                                     "free spot")  # fmt: skip
    fits = on_free = False
    for heading in headings:
        placed = target[:2] + ring @ rotation(heading).T
        inside = lo is None or bool(np.all((placed >= lo) & (placed <= hi)))
        free = blocking is None or not Polygon(placed).buffer(0).intersects(blocking)
        fits |= inside
        on_free |= inside and free
    if not fits:
        raise UnreachableTargetError(
            f"the object does not fit inside the workspace at the target {where}"
            + (" at that heading" if len(target) == 3 else "") + ": unreachable")
    if not on_free:
        raise UnreachableTargetError(f"the object would lie on another object at the target "
                                     f"{where}: choose a free spot")  # fmt: skip


def check_target(target: Any) -> np.ndarray:
    """A target as an array: (x, y) or (x, y, θ), finite; anything else is refused."""
    out = np.asarray(target, dtype=float).reshape(-1)
    if out.shape not in ((2,), (3,)) or not np.all(np.isfinite(out)):
        raise InvalidInputError(f"a target is (x, y) or (x, y, θ), finite: got {target!r}")
    return out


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
    #: |heading error| at the end (rad; None for a position target).
    final_heading_error_rad: float | None = None
    #: A push touched another object (a failure; the simulator's table only).
    collided: bool = False
    #: Pushes the planner preferred but that the obstacle check refused.
    refused: int = 0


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

    `kind`: "proposed" (Eq. 6), "baseline" (its first term only), "oracle": the proposed
    cost on the simulator's true outcome of every action (a `SimTable` only) with no
    uncertainty, the upper bound for any model, or "lookahead": a beam search over sequences
    of pushes (`pushbot.planning.lookahead`), for pose targets and other objects in the way.
    `update_priors` adds each executed push to the priors and refreshes the map (beyond the
    paper). `target` is a table position or pose, or a function of the object's pose once the
    priors are done. "auto": "lookahead" (with `update_priors`) for a pose target or with other
    objects on the table, else "proposed". Success: within `threshold_m`, and for a pose within
    `heading_threshold_deg`. A position target is planned for exactly as the paper does.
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
        lookahead: LookaheadConfig = DEFAULT_LOOKAHEAD,
    ) -> None:
        if kind not in (*PLANNERS, "auto"):
            raise InvalidInputError(f"unknown planner {kind!r}; one of auto, {', '.join(PLANNERS)}")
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
        self.lookahead_config = lookahead
        self.pose = self.view.pose
        self.target = np.zeros(2)
        self.set_target(target(self.pose) if callable(target) else target)
        if kind == "auto":  # the paper's planner where it was made for: a position, a clear way
            around = bool(getattr(table, "obstacle_outlines", lambda: [])())
            self.kind = kind = "lookahead" if len(self.target) == 3 or around else "proposed"
            # the lookahead refits its priors after every push (`lookahead_update` in the
            # evaluation: 99% against 91% among other objects, docs/planning.md)
            self.update_priors = update_priors = update_priors or kind == "lookahead"
        self.steps, self.moved, self.tipped, self.collided, self.refused = 0, 0.0, False, False, 0
        self.path: list[list[float]] = []
        self.last_costs = np.zeros(len(self.amap.angles))
        #: The lookahead's latest best sequence (its predicted poses: the UI's ghosts).
        self.sequence: PushSequence | None = None
        self._detour_cache: tuple[Any, DetourMap] | None = None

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

    def set_target(self, target: Any) -> None:
        """Aim for `target` ((x, y) or (x, y, θ)); refused in one line (`UnreachableTargetError`)
        where the object would not fit inside the table's workspace there (at that heading,
        or at any for a position), or would lie on another object."""
        target = check_target(target)
        refuse_unreachable(target, self.amap.outline(),
                           getattr(self.table, "workspace", None),
                           getattr(self.table, "obstacle_outlines", lambda: [])())  # fmt: skip
        self.target = target

    def outline_at(self, pose: np.ndarray) -> np.ndarray:
        """(K, 2) the object's outline (the map's contour points, in order) placed at table pose
        `pose` (x, y, θ of its centroid): a target's or a predicted pose's footprint."""
        ring = self.amap.outline()
        return np.asarray(pose[:2], float) + ring @ rotation(float(pose[2])).T

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.pose[:2] - self.target[:2]))

    @property
    def heading_error(self) -> float | None:
        """The heading still to turn (rad, in (-π, π]); None for a position target."""
        if len(self.target) < 3:
            return None
        return wrap_angle(float(self.target[2] - self.pose[2]))

    @property
    def success(self) -> bool:
        heading = self.heading_error
        turned = heading is None or abs(heading) < math.radians(self.config.heading_threshold_deg)
        return (self.distance < self.config.threshold_m and turned and not self.tipped
                and not self.collided)  # fmt: skip

    @property
    def done(self) -> bool:
        return self.success or self.tipped or self.collided or self.steps >= self.config.max_steps

    def costs(self) -> np.ndarray:
        """Every map action's cost now (Eq. 6, or the baseline's first term; position only)."""
        return costs(self.amap, self.pose, self.target[:2], self.cost_kind, self.config)

    def plan(self) -> PlannedPush:
        """The next push; its costs over the whole map stay in `last_costs` (for the UI). A
        table that knows of other objects (`blocked(starts, ends)`) has the pushes that would
        hit them left out; none left is refused (`PathBlockedError`)."""
        if self.kind == "lookahead":
            index = self._plan_ahead()
        else:
            index = self._plan_greedy()
        contact, normal, angle = self.amap.world(index, self.pose)
        actions = make_actions(contact[None], normal[None], np.array([angle]), PUSH_LENGTH_M)
        R = rotation(float(self.pose[2]))
        mean, std = self.amap.mean[index], self.amap.std[index]
        return PlannedPush(index, contact, normal, angle, actions.starts[0], actions.ends[0],
                           np.r_[R @ mean[:2], mean[2]], np.r_[rotate_std(std[:2], R), std[2]],
                           float(self.last_costs[index]))  # fmt: skip

    def _plan_greedy(self) -> int:
        self.last_costs = self.costs()
        blocked = getattr(self.table, "blocked", None)
        if blocked is not None:
            starts, ends = self.amap.world_paths(self.pose)
            hits = blocked(starts, ends, self._turns())
            if hits.all():
                raise PathBlockedError(
                    "every push of the map would hit another object on the table: move the "
                    "objects apart"
                )
            if hits.any() and hits[int(np.argmin(self.last_costs))]:
                self.refused += 1  # the push it would have made is left out
            self.last_costs = np.where(hits, np.inf, self.last_costs)
        return choose(self.amap, self.pose, self.target[:2], self.rng, self.cost_kind,
                      self.config, self.last_costs)  # fmt: skip

    def _detour(self, outlines: list[np.ndarray], config: LookaheadConfig) -> DetourMap:
        """The way round the other objects to the target, made again when they or it move."""
        key = (tuple(np.round(self.target[:2], 3)),
               tuple(np.round(np.vstack(outlines), 2).ravel()))  # fmt: skip
        if self._detour_cache is None or self._detour_cache[0] != key:
            ring = self.amap.contacts
            grow = float(np.linalg.norm(ring, axis=1).mean()) + config.clearance_m
            self._detour_cache = (key, DetourMap(self.target, self.pose, outlines, grow))
        return self._detour_cache[1]

    def _turns(self) -> np.ndarray:
        """How far each map action may turn the object (rad): its predicted turn and
        `TURN_STDS` of its std, for the obstacle check."""
        return np.abs(self.amap.mean[:, 2]) + TURN_STDS * self.amap.std[:, 2]

    def _plan_ahead(self) -> int:
        """The first push of the best sequence; a first push the table's exact obstacle check
        refuses is left out and the search run again."""
        outlines = getattr(self.table, "obstacle_outlines", lambda: [])()
        config = self.lookahead_config
        tip = getattr(self.table, "tip_radius", None)
        if tip is not None:
            config = replace(config, tip_radius_m=float(tip))
        search = Lookahead(self.amap, config, ClearanceMap(outlines) if outlines else None,
                           getattr(self.table, "workspace", None),
                           self._detour(outlines, config) if outlines else None)  # fmt: skip
        blocked = getattr(self.table, "blocked", None) if outlines else None
        exclude = np.zeros(len(self.amap.angles), bool)
        checked = np.zeros(len(self.amap.angles), bool)
        if blocked is not None:
            starts, ends = self.amap.world_paths(self.pose)
            turns = self._turns()
        for _ in range(MAX_REPLANS):
            sequence, scores = search.plan(self.pose, self.target, exclude)
            if sequence is None:
                raise PathBlockedError(
                    "no push keeps the object inside the workspace and clear of the other "
                    "objects on the table: move them apart or choose another target"
                )
            first = sequence.indices[0]
            if blocked is None or checked[first]:
                break
            # the exact check, on the best first pushes at once (one shapely test each)
            order = np.argsort(scores)
            batch = order[np.isfinite(scores[order]) & ~checked[order]][:REPLAN_BATCH]
            hits = blocked(starts[batch], ends[batch], turns[batch])
            checked[batch] = True
            exclude[batch[hits]] = True
            if not exclude[first]:
                break
            self.refused += 1
        else:
            raise PathBlockedError(f"the obstacle check refused the planner's best pushes "
                                   f"{MAX_REPLANS} times: move the objects apart")  # fmt: skip
        self.sequence = sequence
        self.last_costs = np.where(exclude, np.inf, scores)
        return first

    def execute(self, planned: PlannedPush) -> np.ndarray:
        """Push, look, and return the new pose. A push that tips the object fails the trial."""
        if self.done:
            raise InvalidInputError("the trial is over: nothing more to push")
        try:
            self.table.push(planned.contact, planned.normal, planned.angle, PUSH_LENGTH_M)
        except ObstacleContactError:  # it hit another object: the trial fails
            self.collided = True
            raise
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
        heading = self.heading_error
        return TrialResult(self.success, pushes, self.moved, self.distance, self.path,
                           tipped=self.tipped,
                           final_heading_error_rad=None if heading is None else abs(heading),
                           collided=self.collided, refused=self.refused)  # fmt: skip


def run_trial(
    table: Table,
    predictor: Predictor,
    target: np.ndarray | Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    kind: str = "proposed",
    config: PlannerConfig = DEFAULT_CONFIG,
    update_priors: bool = False,
    lookahead: LookaheadConfig = DEFAULT_LOOKAHEAD,
    before_pushing: Callable[[Trial], None] | None = None,
) -> TrialResult:
    """Priors, the map, then push until at `target` or `max_steps` pushes (see `Trial` for the
    arguments); `before_pushing(trial)` runs once the priors are done (the evaluation places
    an obstacle there)."""
    if kind not in PLANNERS:
        raise InvalidInputError(f"unknown planner {kind!r}; one of {', '.join(PLANNERS)}")
    trial = Trial(table, predictor, collect_priors(table, rng), target, rng, kind, config,
                  update_priors, lookahead)  # fmt: skip
    if before_pushing is not None:
        before_pushing(trial)
    while not trial.done:
        try:
            trial.execute(trial.plan())
        except SimulationError:
            break
    return trial.result()
