"""Recorded sessions on a rig: prior-push collection and planning trials.

Both run on any rig (the pybullet stand-ins or the real robot): every look is the eye-in-hand
camera and perception, every push goes through the rig's safety layer. Each look and push is
written to the session directory as it happens (`pushbot.sessions.log`), so a session killed at
any moment resumes with `resume=True`, losing no push and repeating none. A device fault (camera
timeout, arm error, e-stop) stops the arm, is recorded, and raises `SessionFault`.

Observers (the recorder, the web UI) are told of every look, plan and push.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import ChoiceError
from calibration.pointcloud import dense_points
from hardware.errors import (
    DeviceError,
    InvalidInputError,
    PushbotError,
    SafetyError,
    TablePlaneError,
)
from pushbot.errors import ObjectUnfitError, PathBlockedError, SessionFault
from pushbot.planning.planner import DEFAULT_CONFIG, PlannerConfig
from pushbot.planning.rig_table import RigTable
from pushbot.planning.trial import (
    PUSH_LENGTH_M,
    Trial,
    View,
    express_priors,
    plan_prior,
)
from pushbot.sessions.log import META_FILE, SessionLog
from pushbot.sessions.observers import Look, Observer, as_observer
from pushbot.sessions.targets import target_from_spec
from sim_backend.errors import SimulationError

PRIOR, PLAN = "prior", "plan"
POINT_STRIDE = 8  # every 8th pixel for the recorded / shown point cloud


def prepare_session(directory: Path, kind: str, resume: bool) -> None:
    """Refuse a wrong directory before anything moves (what `SessionLog` would refuse)."""
    if Path(directory).exists() and not Path(directory).is_dir():
        raise InvalidInputError(f"{directory} is a file, not a session directory")
    meta = Path(directory) / META_FILE
    exists = meta.exists()
    if resume and not exists:
        raise InvalidInputError(f"{directory}: no session to resume; start one without --resume")
    if resume:
        try:
            found = json.loads(meta.read_text()).get("kind")
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"{meta}: unreadable session file ({exc})") from None
        if found != kind:
            raise InvalidInputError(f"{directory} holds a {found} session, not a {kind} one")
    if not resume and exists:
        raise InvalidInputError(f"{directory} already holds a session: continue it with "
                                "--resume or choose another directory")  # fmt: skip


def look(table: RigTable) -> Look:
    """Observe, and keep the frame's arrays (colour, depth, masks, points) for the record."""
    return look_from_last(table, table.observe())


def _sim_pose(table: RigTable) -> list[float] | None:
    scene = table.rig.scene
    return None if scene is None else [float(v) for v in scene.object_pose()]


def _last_pose(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    return next((r for r in reversed(records) if "after_pose" in r or "before_pose" in r), None)


def _frame(log: SessionLog) -> str:
    """The θ frame a session's records are in: that of the priors it continues (a trial) or
    its own (a prior session)."""
    return str(Path(log.meta.get("priors") or log.directory).resolve())


def _restore(
    table: RigTable, reference: dict[str, np.ndarray], last: dict[str, Any], frame: str
) -> None:
    """Continue a session's tracking: its reference mask and θ and its last θ, and in the
    stand-in the object where the record last saw it (a real object simply stays there). A
    table already tracking in that session's frame (the same process) keeps its live state."""
    if getattr(table, "frame", None) == frame:
        return
    pose = last.get("after_pose", last.get("before_pose"))
    table.tracker.restore(reference["mask_topdown"], float(reference["theta"][0]), float(pose[2]))
    table.last_xy = np.asarray(pose[:2], dtype=float)
    table.frame = frame
    sim = last.get("sim_pose_after", last.get("sim_pose_before"))
    if table.rig.scene is not None and sim is not None:
        table.rig.scene.place_object(np.asarray(sim))


def _first_look(
    table: RigTable, log: SessionLog, obs: Observer, step: int,
    reference_from: tuple[SessionLog, dict[str, Any]] | None = None,
) -> Look:  # fmt: skip
    """The session's first look in this process, continuing its records (or, for a new trial,
    those of its priors: `reference_from`)."""
    last = _last_pose(log.records)
    if last is not None:
        _restore(table, log.load_view("views/reference.npz"), last, _frame(log))
    elif reference_from is not None:
        source, source_last = reference_from
        reference = source.load_view("views/reference.npz")
        _restore(table, reference, source_last, _frame(log))
        log.save_view("reference", reference)
    try:
        first = look(table)
    except (ObjectUnfitError, ChoiceError, TablePlaneError) as exc:  # bad input, not a fault
        raise type(exc)(f"{exc}; nothing was pushed") from None
    except (DeviceError, InvalidInputError, SafetyError) as exc:
        try:
            table.rig.pusher.stop()
        except PushbotError:
            pass
        raise SessionFault(f"{exc} at the session's first look; nothing was pushed, the records "
                           f"in {log.directory} are intact") from None  # fmt: skip
    if not (log.directory / "views" / "reference.npz").exists():  # a new session's own frame
        log.save_view("reference", {"mask_topdown": first.arrays["mask_topdown"],
                                    "theta": np.array([first.view.pose[2]])})  # fmt: skip
        table.frame = _frame(log)
    obs.on_look(step, first)
    return first


def _fault(log: SessionLog, table: RigTable, kind: str, index: int, exc: Exception) -> SessionFault:
    try:
        table.rig.pusher.stop()
    except PushbotError:
        pass  # already stopped (an e-stop or a controller error halts it by itself)
    log.append({"kind": kind, "status": "fault", "index": index, "error": str(exc)})
    done = len(log.pushes(kind)[0])
    return SessionFault(f"{exc} during {kind} push {index}; motion stopped, {done} pushes saved in "
                        f"{log.directory}")  # fmt: skip


def _start(log: SessionLog, table: RigTable, kind: str, index: int, current: Look,
           view_path: str | None, push: Any, **fields: Any) -> dict[str, Any]:  # fmt: skip
    """Record a push before it moves anything (its view saved unless already on disk)."""
    record = {"kind": kind, "status": "started", "index": index,
              "before_pose": current.view.pose, "contact": push.contact, "normal": push.normal,
              "angle": push.angle, "start": push.start, "end": push.end,
              "length": PUSH_LENGTH_M, **fields, "sim_pose_before": _sim_pose(table),
              "before_view": view_path or log.save_view(f"{kind}-{index:03d}-before",
                                                        current.arrays)}  # fmt: skip
    log.append(record)
    return record


def _finish(log: SessionLog, table: RigTable, kind: str, index: int, current: Look,
            **fields: Any) -> dict[str, Any]:  # fmt: skip
    """Record a push's measured outcome and the look after it."""
    record = {"kind": kind, "status": "done", "index": index, "after_pose": current.view.pose,
              **fields, "after_view": log.save_view(f"{kind}-{index:03d}-after", current.arrays),
              "sim_pose_after": _sim_pose(table)}  # fmt: skip
    log.append(record)
    return record


def _complete_pending(
    log: SessionLog, kind: str, pending: dict[str, Any] | None, now: Look, obs: Observer,
    table: RigTable,
) -> None:  # fmt: skip
    """A push started but not recorded as done: where the object is now is its outcome; it is
    marked interrupted (it may have stopped part-way) and not used as a prior."""
    if pending is None:
        return
    record = {"kind": kind, "status": "done", "index": pending["index"], "interrupted": True,
              "after_pose": now.view.pose, "after_view": log.save_view(
                  f"{kind}-{pending['index']:03d}-after", now.arrays),
              "sim_pose_after": _sim_pose(table)}  # fmt: skip
    log.append(record)
    obs.on_push({**pending, **record}, None)
    obs.on_message(f"{kind} push {pending['index']} was interrupted; recorded where it left the "
                   "object, not used as a prior")  # fmt: skip


def collect_priors_session(
    table: RigTable,
    directory: Path,
    pushes: int = 12,
    resume: bool = False,
    seed: int = 0,
    observer: Observer | Sequence[Observer] | None = None,
    meta: dict[str, Any] | None = None,
    should_continue: Callable[[], bool] = lambda: True,
    before: Callable[[SessionLog], None] | None = None,
) -> SessionLog:
    """Perceive the object and make `pushes` prior pushes, recording each as it happens.
    `before(log)` runs once the directory is open (a resumed recording replays it)."""
    if not 1 <= pushes <= 100:
        raise InvalidInputError("--pushes must be within 1..100")
    obs = as_observer(observer)
    log = SessionLog(directory, {"kind": "priors", "pushes": pushes, "seed": seed,
                                 **(meta or {})}, resume)  # fmt: skip
    pushes = int(log.meta.get("pushes", pushes))
    seed = int(log.meta.get("seed", seed))
    if before is not None:
        before(log)
    done, pending = log.pushes(PRIOR)
    current = _first_look(table, log, obs, len(done))
    _complete_pending(log, PRIOR, pending, current, obs, table)
    done, _ = log.pushes(PRIOR)
    index = max([r["index"] for r in done], default=-1) + 1
    valid = sum(not r.get("interrupted") for r in done)
    current_path = None  # the latest look's file: the next push's before view
    while valid < pushes and should_continue():
        prior = plan_prior(current.view, np.random.default_rng([seed, index]),
                           table.reach_box(), table.blocked)  # fmt: skip
        guess = _predict_prior(log, current, prior)
        started = _start(log, table, PRIOR, index, current, current_path, prior,
                         **({} if guess is None else {"predicted": guess}))  # fmt: skip
        try:
            table.push(prior.contact, prior.normal, prior.angle, PUSH_LENGTH_M)
            current = look(table)
        except (PushbotError, OSError) as exc:
            # a device, the object lost from view, a refused push, a tipped object, a full disk
            raise _fault(log, table, PRIOR, index, exc) from None
        record = _finish(log, table, PRIOR, index, current)
        current_path = record["after_view"]
        obs.on_look(index + 1, current)
        obs.on_prior({**started, **record})
        obs.on_push({**started, **record}, None)
        index += 1
        valid += 1
    return log


#: From this many prior pushes on, each next one is predicted before it is made (the physics
#: model fitted to those so far): the session shows how well the object is being learnt.
PREDICT_PRIORS_FROM = 4


def _predict_prior(log: SessionLog, current: Look, prior: Any) -> list[float] | None:
    """The physics model's prediction of the next prior push (table axes: dx, dy, dθ) from
    the session's pushes so far; None with too few, or priors that identify nothing yet."""
    from pushbot.model.predictors import PhysicsPredictor
    from pushbot_base.topdown import METRES_PER_PIXEL

    done, _ = log.pushes(PRIOR)
    if sum(not r.get("interrupted") for r in done) < PREDICT_PRIORS_FROM:
        return None
    priors = session_priors(log, current.view.pose)
    centre = np.asarray(current.view.centre, float)
    model = PhysicsPredictor()
    try:
        model.set_object(current.view.mask, METRES_PER_PIXEL, priors["starts"] - centre,
                         priors["ends"] - centre, priors["outcomes"])  # fmt: skip
    except InvalidInputError:  # e.g. every push so far at one point: nothing to fit yet
        return None
    mean, _ = model.predict((prior.start - centre)[None], (prior.end - centre)[None])
    return [float(v) for v in mean[0]]


def session_priors(log: SessionLog, reference: np.ndarray) -> dict[str, np.ndarray]:
    """The session's completed, uninterrupted prior pushes, re-expressed at pose `reference`."""
    done, _ = log.pushes(PRIOR)
    records = [(np.asarray(r["before_pose"]), np.asarray(r["start"]), np.asarray(r["end"]),
                np.asarray(r["after_pose"])) for r in done if not r.get("interrupted")]  # fmt: skip
    if not records:
        raise InvalidInputError(f"{log.directory}: the session has no completed prior pushes")
    return express_priors(records, reference)


def open_priors(directory: Path) -> SessionLog:
    """An existing prior-push session, for a trial."""
    if not (Path(directory) / META_FILE).is_file():
        raise InvalidInputError(
            f"{directory}: not a prior-push session (no {META_FILE}); make one with "
            "pushbot collect-priors --out DIR"
        )
    return SessionLog(directory, {"kind": "priors"}, resume=True)


def open_trial(directory: Path) -> SessionLog:
    """An existing trial's records."""
    return SessionLog(directory, {"kind": "trial"}, resume=True)


def trial_session(
    table: RigTable,
    predictor: Any,
    priors_dir: Path,
    directory: Path,
    target: str | None,
    distance: float = 0.3,
    planner: str = "proposed",
    config: PlannerConfig = DEFAULT_CONFIG,
    resume: bool = False,
    seed: int = 0,
    observer: Observer | Sequence[Observer] | None = None,
    should_continue: Callable[[], bool] = lambda: True,
    before: Callable[[SessionLog], None] | None = None,
    retarget: Callable[[], np.ndarray | None] | None = None,
    meta: dict[str, Any] | None = None,
) -> tuple[SessionLog, Trial]:
    """From a prior session's priors, push to the target until success or the push limit,
    recording every step like the priors. `retarget()` may return a new target (the UI's),
    taken between pushes; `meta` goes into a new session's file."""
    obs = as_observer(observer)
    priors_log = open_priors(priors_dir)
    done_priors, _ = priors_log.pushes(PRIOR)
    if not done_priors:
        raise InvalidInputError(f"{priors_dir}: the session has no completed prior pushes")
    log = SessionLog(directory, {"kind": "trial", "priors": str(priors_dir), "planner": planner,
                                 "seed": seed, "max_steps": config.max_steps,
                                 "threshold_m": config.threshold_m, **(meta or {})},
                     resume)  # fmt: skip
    finished = [r for r in log.records if r["kind"] == "result"]
    if finished:
        r = finished[-1]
        why = r.get("ended", "ended")
        raise InvalidInputError(f"the trial in {directory} is over ({why}, {r['pushes']} "
                                "pushes): start another with a new --out")  # fmt: skip
    if before is not None:
        before(log)
    steps, pending = log.pushes(PLAN)
    # a new trial continues its priors' tracking (the same θ frame); a resumed one its own
    current = _first_look(table, log, obs, len(steps), (priors_log, done_priors[-1]))
    _complete_pending(log, PLAN, pending, current, obs, table)
    steps, _ = log.pushes(PLAN)
    priors = {"view": current.view, **session_priors(priors_log, current.view.pose)}
    set_targets = [r["target"] for r in log.records if r["kind"] == "target"]
    if set_targets:  # resumed: the latest target
        goal = np.asarray(set_targets[-1], dtype=float)
    else:
        goal = target_from_spec(target, current.view.pose, distance, table.rig.config.safety, seed)
        log.append({"kind": "target", "status": "set", "index": 0, "target": goal})
    rng = np.random.default_rng([seed, len(steps)])
    trial = Trial(table, predictor, priors, goal, rng, planner, config)  # refuses unreachable
    trial.steps = len(steps)
    trial.path = [list(r["after_pose"]) for r in steps]
    obs.on_map(trial)
    index = max([r["index"] for r in steps], default=-1) + 1
    current_path = None

    refused: list[np.ndarray] = []

    def retargeted() -> bool:
        """A new target from the operator, taken between pushes and recorded."""
        new = retarget() if retarget is not None else None
        if new is None or any(len(new) == len(t) and np.allclose(new, t)
                              for t in (trial.target, *refused)):  # fmt: skip
            return False
        try:
            trial.set_target(new)
        except InvalidInputError as exc:  # the UI's target is refused: the trial keeps its own
            refused[:] = [np.asarray(new, dtype=float)]  # said once, until it changes
            obs.on_message(f"target refused: {exc}")
            return False
        log.append({"kind": "target", "status": "set", "index": index, "target": trial.target})
        obs.on_map(trial)
        return True

    ended = ""
    while not trial.done:
        if retargeted() and trial.done:  # the new target is where the object already is
            break
        try:
            planned = trial.plan()
        except PathBlockedError as exc:  # every push would hit another object: it ends here
            log.append({"kind": PLAN, "status": "fault", "index": index, "error": str(exc)})
            obs.on_message(f"trial ended: {exc}")
            ended = str(exc)
            break
        obs.on_plan(index, trial, planned)
        if not should_continue():  # (the UI waits here for step / run)
            break
        if retargeted():  # moved while waiting: show the push toward it, and wait again
            continue
        before = trial.pose.copy()
        started = _start(log, table, PLAN, index, current, current_path, planned,
                         before_pose=before, predicted=planned.predicted,
                         predicted_std=planned.predicted_std, cost=planned.cost,
                         target=trial.target)  # fmt: skip
        try:
            trial.execute(planned)
            current = look_from_last(table, trial.view)
        except (DeviceError, InvalidInputError) as exc:
            raise _fault(log, table, PLAN, index, exc) from None
        except (SimulationError, SafetyError) as exc:  # tipped over / a push refused: it ends
            log.append({"kind": PLAN, "status": "fault", "index": index, "error": str(exc)})
            obs.on_message(f"trial ended: {exc}")
            ended = str(exc)
            break
        except (PushbotError, OSError) as exc:  # anything else: never a push left open
            raise _fault(log, table, PLAN, index, exc) from None
        measured = np.r_[trial.pose[:2] - before[:2], trial.pose[2] - before[2]]
        record = _finish(log, table, PLAN, index, current, after_pose=trial.pose,
                         measured=measured, distance_m=trial.distance)  # fmt: skip
        current_path = record["after_view"]
        obs.on_look(index + 1, current)
        obs.on_push({**started, **record}, trial)
        index += 1
    if trial.done or ended:
        log.append({"kind": "result", "status": "done", "index": index, "success": trial.success,
                    "ended": ended or ("reached" if trial.success else "push limit"),
                    "pushes": trial.steps, "final_distance_m": trial.distance})  # fmt: skip
    return log, trial


def others_image(perception: Any) -> np.ndarray:
    """(H, W) uint8 0/255: the image masks of the objects other than the pushed one."""
    from calibration.choice import union_image

    return union_image(perception.others, perception)


def look_from_last(table: RigTable, view: View) -> Look:
    """The look `table` just made, as `view`, with the frame's arrays."""
    frame, perception = table.last_frame, table.last_perception
    points = dense_points(frame.depth, frame.intrinsics, frame.T_base_camera, POINT_STRIDE)
    points = points.reshape(-1, 3)
    colour = frame.colour[::POINT_STRIDE, ::POINT_STRIDE].reshape(-1, 3)
    ok = np.isfinite(points).all(axis=1)
    return Look(view, {
        "colour": frame.colour, "depth": frame.depth.astype(np.float32),
        "mask_image": perception.mask_image, "others_image": others_image(perception),
        "mask_topdown": view.mask.astype(np.uint8),
        "pose": view.pose, "centre": np.asarray(view.centre),
        "T_base_camera": frame.T_base_camera, "T_world_table": perception.T_world_table,
        "K": np.array([float(getattr(frame.intrinsics, k)) for k in ("fx", "fy", "cx", "cy")]),
        "points": points[ok].astype(np.float32), "point_colours": colour[ok],
        "tool_xyz": np.asarray(table.rig.pusher.tool_pose().position, dtype=float),
    })  # fmt: skip
