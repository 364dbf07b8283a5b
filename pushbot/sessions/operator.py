"""The operator's controls on one rig, independent of any UI: jobs run one at a time on a worker
thread (look, collect priors, plan a trial), and a trial advances only when allowed (step, run,
pause). The emergency stop acts at once, from whichever thread calls it.

Sessions are the recorded ones of `pushbot.sessions`, under one directory:
`ROOT/priors` and `ROOT/trial-N`, with one recording `ROOT/recording.rrd`.
"""

from __future__ import annotations

import math
import threading
import traceback
from collections.abc import Callable
from dataclasses import replace
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError, PushbotError
from pushbot.planning.planner import DEFAULT_CONFIG, POSE_MAX_STEPS, PlannerConfig
from pushbot.planning.rig_table import RigTable
from pushbot.planning.trial import Trial, check_target
from pushbot.rig.build import camera_mount
from pushbot.sessions.log import META_FILE
from pushbot.sessions.observers import Observer, Observers
from pushbot.sessions.recording import Recorder
from pushbot.sessions.runners import (
    PLAN,
    PRIOR,
    collect_priors_session,
    look,
    open_priors,
    open_trial,
    trial_session,
)

#: The label of the shipped network checkpoint (`hybrid`), offered beside the default physics.
SHIPPED = "shipped"
#: The default model's label: `pushbot.model.predictors.PHYSICS` (not imported: it loads torch).
PHYSICS = "physics"


class OperatorState(Enum):
    """What the operator's worker is doing; the value is what the UI shows."""

    IDLE = "idle"
    LOOKING = "look"
    COLLECTING = "collect priors"
    PLANNING = "plan"
    WAITING = "waiting for step / run"
    PUSHING = "pushing"


class Operator:
    """What the panel's buttons do. `observers` are told of everything (the UI, the recorder)."""

    def __init__(
        self,
        rig: Any,
        root: Path,
        observers: list[Observer] | None = None,
        checkpoints: dict[str, Path | None] | None = None,
        pushes: int = 12,
        seed: int = 0,
        config: PlannerConfig = DEFAULT_CONFIG,
        recording: Path | None = None,
        nominal_mount: bool = False,
    ) -> None:
        #: Where the camera's pose comes from (a real camera's guessed mount needs
        #: `nominal_mount`); recorded with every session, shown in the UI.
        self.mount = camera_mount(rig.config, nominal_mount)
        self.rig, self.table = rig, RigTable(rig)
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.recorder = Recorder(
            recording or _fresh(self.root / "recording.rrd"),
            f"pushbot-{self.root.name}",
            rig.config.safety,
        )
        self.observer = Observers([self.recorder, _TrialWatch(self), *(observers or [])])
        self.checkpoints = checkpoints or {PHYSICS: None, SHIPPED: None}
        self.model = next(iter(self.checkpoints))
        self.planner = "auto"  # the paper's for a position on a clear table, else lookahead
        self.pushes, self.seed, self.config = pushes, seed, config
        self.target: np.ndarray | None = None
        self.trial: Trial | None = None
        self.trials = 0
        self._state = OperatorState.IDLE
        self._predictors: dict[str, Any] = {}
        self._gate = threading.Condition()
        self._allowed = 0.0
        self._cancel = False
        self._job: threading.Thread | None = None
        self._jobs = threading.Lock()
        #: The error that ended the last job, if any (a `SessionFault` for a device fault).
        self.error: PushbotError | None = None
        self._pushes_recorded = 0

    # ---- jobs -------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self._job is not None and self._job.is_alive()

    @property
    def state(self) -> OperatorState:
        return self._state

    def _set_state(self, state: OperatorState) -> None:
        with self._gate:
            self._state = state
            self._gate.notify_all()

    def wait_for_state(self, *states: OperatorState, timeout: float | None = None) -> bool:
        """Block until the operator is in one of `states` (True), or back to idle: its job ended
        (False unless idle was asked for)."""
        with self._gate:
            self._gate.wait_for(
                lambda: self._state in states or self._state is OperatorState.IDLE, timeout
            )
            return self._state in states

    def _submit(self, job: OperatorState, work: Callable[[], None]) -> bool:
        name = job.value

        def run() -> None:
            try:
                work()
            except PushbotError as exc:
                self.error = exc
                self.say(f"{name} stopped: {exc}")
            except Exception as exc:  # a bug: say it in the log rather than die silently
                self.say(f"{name} failed: {type(exc).__name__}: {exc}")
                traceback.print_exc()
            finally:
                self._set_state(OperatorState.IDLE)
                self.observer.on_message(f"ready ({name} ended)")

        with self._jobs:  # one job at a time, even with clicks from several tabs at once
            if self.busy:
                self.say(f"busy ({self.state.value}): {name} not started")
                return False
            with self._gate:  # a new job starts uncancelled (an e-stop cancels the one under way)
                self._cancel, self._allowed = False, 0
            self.error = None
            self._set_state(job)
            self._job = threading.Thread(target=run, name=f"pushbot-{name}", daemon=True)
            self._job.start()
        return True

    def wait(self, timeout: float | None = None) -> None:
        """Until the current job ends (tests and the demo)."""
        if self._job is not None:
            self._job.join(timeout)

    def say(self, text: str) -> None:
        self.observer.on_message(text)

    def look(self) -> bool:
        return self._submit(
            OperatorState.LOOKING, lambda: self.observer.on_look(0, look(self.table))
        )

    def collect_priors(self) -> bool:
        priors = self.root / "priors"

        def work() -> None:
            resume = (priors / META_FILE).exists()
            self.say(("continuing" if resume else "collecting") + f" {self.pushes} prior pushes")
            log = collect_priors_session(
                self.table,
                priors,
                self.pushes,
                resume,
                self.seed,
                self.observer,
                {"camera_mount": self.mount},
                should_continue=self._not_cancelled,
            )
            done, _ = log.pushes(PRIOR)
            self._pushes_recorded = max(self._pushes_recorded, len(done))
            self.say(f"{len(done)} prior pushes recorded in {priors}")

        return self._submit(OperatorState.COLLECTING, work)

    def plan(self) -> bool:
        """Start a trial from the priors: the map, the next push shown, then wait for step/run."""
        priors = self.root / "priors"
        if not (priors / META_FILE).exists():
            self.say("collect the prior pushes first")
            return False
        if self.target is None:
            self.say("set a target first: click the table or drag the target marker")
            return False

        def work() -> None:
            open_priors(priors)  # refuses a broken session before the arm moves
            predictor = self._predictor()
            self.trials += 1
            while (self.root / f"trial-{self.trials}").exists():  # an earlier run's trials
                self.trials += 1
            directory = self.root / f"trial-{self.trials}"
            self.recorder.start_trial(self._pushes_recorded)
            target = target_spec(self.target)
            self.say(f"trial {self.trials}: planning to {target_text(self.target)} with "
                     f"{self.planner}")  # fmt: skip
            try:
                log, trial = trial_session(self.table, predictor, priors, directory, target,
                                           planner=self.planner, config=self._config(),
                                           seed=self.seed + self.trials, observer=self.observer,
                                           should_continue=self._permission,
                                           retarget=lambda: self.target,
                                           meta={"camera_mount": self.mount})  # fmt: skip
            finally:  # the next trial's pushes go after these on the recording's timeline
                if (directory / "pushes.jsonl").exists():
                    steps, pending = open_trial(directory).pushes(PLAN)
                    self._pushes_recorded += len(steps) + (pending is not None)
            self.trial = trial
            word = "reached the target" if trial.success else "stopped"
            self.say(
                f"trial {self.trials} {word}: {trial.steps} pushes, "
                f"{trial.distance * 1000:.0f} mm from the target"
            )

        return self._submit(OperatorState.PLANNING, work)

    def _predictor(self) -> Any:
        if self.model not in self._predictors:
            from pushbot.model.checkpoint import shipped_checkpoint
            from pushbot.model.loader import load_predictor

            self.say(f"loading model {self.model}")
            if self.model == PHYSICS:  # identified from the priors: no checkpoint
                self._predictors[self.model] = load_predictor(PHYSICS)
            else:
                path = self.checkpoints[self.model] or shipped_checkpoint()
                self._predictors[self.model] = load_predictor(None, path)
        return self._predictors[self.model]

    # ---- trial pacing ---------------------------------------------------------------------
    def _permission(self) -> bool:
        """Block until a push is allowed (step / run) or the trial is cancelled."""
        with self._gate:
            self._state = OperatorState.WAITING if self._allowed <= 0 else OperatorState.PUSHING
            self._gate.notify_all()
            while self._allowed <= 0 and not self._cancel:
                self._gate.wait(0.1)
            if self._cancel:
                return False
            self._allowed -= 1
            self._state = OperatorState.PUSHING
            self._gate.notify_all()
            return True

    def _not_cancelled(self) -> bool:
        with self._gate:
            return not self._cancel

    def step(self) -> None:
        self._allow(1)

    def run(self) -> None:
        self._allow(math.inf)

    def _allow(self, pushes: float) -> None:
        if not self.busy or self.state not in (OperatorState.WAITING, OperatorState.PUSHING):
            self.say("plan a trial first")
            return
        with self._gate:
            self._allowed = pushes
            self._gate.notify_all()

    def pause(self) -> None:
        """Finish the push under way, then wait (a prior collection stops; resume continues)."""
        with self._gate:
            self._allowed = 0
            if self.state is OperatorState.COLLECTING:
                self._cancel = True
            self._gate.notify_all()
        self.say("paused")

    def emergency_stop(self) -> None:
        """Halt the pusher now and latch; the job in progress stops with a recorded fault."""
        self.rig.pusher.emergency_stop()
        with self._gate:
            self._allowed, self._cancel = 0, True
            self._gate.notify_all()
        self.say("EMERGENCY STOP: the pusher is halted and latched; clear it to move again")

    def clear_emergency_stop(self) -> None:
        self.rig.pusher.clear_emergency_stop()
        self.say("emergency stop cleared")

    def object_at(self, xy: np.ndarray) -> bool:
        """Whether table point `xy` is on (within 3 cm of) an object the latest look saw."""
        from calibration.choice import PICK_TOLERANCE_M

        seen = self.table.candidates
        if seen is None:
            return False
        return min(o.distance_to(tuple(xy)) for o in seen.objects) <= PICK_TOLERANCE_M

    def choose_object(self, xy: np.ndarray) -> bool:
        """Push the object at table point `xy` from now on (its θ tracked afresh) and look at
        it; refused while a job runs (a session keeps the object it started with)."""
        chosen = np.asarray(xy, dtype=float)

        def work() -> None:  # in the job, so no other job can start between choice and look
            self.table.choose(chosen)
            self.say(f"object at ({chosen[0]:.3f}, {chosen[1]:.3f}) chosen: looking at it")
            self.observer.on_look(0, look(self.table))

        return self._submit(OperatorState.LOOKING, work)

    def join_object(self, xy: np.ndarray) -> bool:
        """Join the piece at table point `xy` to the object being pushed (perception saw it
        in pieces) and look at it; refused while a job runs, and in the log (one line) when
        there is nothing to join to or the piece is another object."""
        point = np.asarray(xy, dtype=float)

        def work() -> None:
            whole = self.table.join_at(point)
            self.say(f"piece at ({point[0]:.3f}, {point[1]:.3f}) joined: the object is "
                     f"{len(whole.parts_xy)} pieces, {whole.area_m2 * 1e4:.0f} cm²; looking at "
                     "it")  # fmt: skip
            self.observer.on_look(0, look(self.table))

        return self._submit(OperatorState.LOOKING, work)

    def _config(self) -> PlannerConfig:
        """The planner's settings for the current target: a pose gets `POSE_MAX_STEPS` pushes
        at least."""
        if self.target is not None and len(self.target) == 3:
            return replace(self.config, max_steps=max(self.config.max_steps, POSE_MAX_STEPS))
        return self.config

    def set_target(self, target: np.ndarray | tuple[float, ...]) -> bool:
        """A new target (table frame): (x, y), or (x, y, θ) with the object's heading (rad);
        refused outside the workspace. A trial under way takes it between pushes (and records
        it)."""
        limits = self.rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        try:
            goal = check_target(target).copy()  # its own: the heading is wrapped in place
        except InvalidInputError as exc:
            self.say(f"target refused: {exc}")
            return False
        x, y = float(goal[0]), float(goal[1])
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            self.say(f"target ({x:.3f}, {y:.3f}) is outside the workspace: unreachable")
            return False
        if len(goal) == 3:
            goal[2] = math.remainder(float(goal[2]), math.tau)  # in [-π, π]
        self.target = goal  # a trial under way takes it before its next push
        return True

    def close(self) -> None:
        with self._gate:
            self._cancel = True
            self._gate.notify_all()
        self.wait(30)
        self.recorder.close()


class _TrialWatch(Observer):
    """Keeps the operator's hold on the trial in progress (its target follows the UI's)."""

    def __init__(self, operator: Operator) -> None:
        self.operator = operator

    def on_map(self, trial: Trial) -> None:
        self.operator.trial = trial


def target_spec(target: np.ndarray) -> str:
    """The trial session's `X,Y` (metres) or `X,Y,DEG` (and the heading in degrees)."""
    spec = f"{float(target[0])},{float(target[1])}"
    return spec + (f",{math.degrees(float(target[2]))}" if len(target) == 3 else "")


def target_text(target: np.ndarray) -> str:
    """A target as the log and the panel print it: `(x, y) m` and, for a pose, its heading."""
    text = f"({float(target[0]):.3f}, {float(target[1]):.3f}) m"
    return text + (f", heading {math.degrees(float(target[2])):.0f}°" if len(target) == 3 else "")


def _fresh(path: Path) -> Path:
    """`path`, or path-2, path-3, ... where an earlier run's recording is already there."""
    n = 1
    candidate = path
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return candidate
