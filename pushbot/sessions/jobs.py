"""The recorded sessions as whole jobs on a rig from its config, as `collect-priors` and `trial`
run them: the rig connected, the recording and a progress bar beside the log, a resumed session's
recording rebuilt first, and everything closed whatever happens."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import ChoiceError
from hardware.config import RigConfig
from hardware.errors import TablePlaneError
from pushbot.errors import ObjectUnfitError, UnreachableTargetError
from pushbot.planning.rig_table import RigTable
from pushbot.rig.build import build_rig, camera_mount, load_rig_config
from pushbot.sessions.log import SessionLog
from pushbot.sessions.observers import ProgressObserver
from pushbot.sessions.recording import Recorder, replay
from pushbot.sessions.runners import (
    PLAN,
    PRIOR,
    collect_priors_session,
    open_priors,
    prepare_session,
    trial_session,
)
from pushbot_base.files import removed_if_new


def connected_table(config: RigConfig | Path) -> tuple[Any, RigTable]:
    """The rig of `config` (a file or a loaded one), connected, and its table."""
    rig = build_rig(config)
    rig.connect()
    return rig, RigTable(rig)


def session_meta(config: RigConfig, nominal_mount: bool) -> dict[str, str]:
    """What a session records of its rig; a real camera's guessed mount is refused here,
    before anything connects, unless `nominal_mount`."""
    return {"config": str(config.source),
            "camera_mount": camera_mount(config, nominal_mount)}  # fmt: skip


@contextmanager
def recorded_rig(
    config: RigConfig, out: Path, kind: str, total: int, unit: str
) -> Iterator[tuple[RigTable, Recorder, ProgressObserver]]:
    """The connected rig's table, the session's recording and a progress bar of `total`
    `unit`, all closed whatever happens (a new directory refused for its object: removed)."""
    # a new directory whose object is refused at the first look (too flat or too tall for the
    # pusher, one of several and none chosen, none at the point chosen, a table plane off the
    # config, a target it cannot reach) is removed again
    with removed_if_new(out, (ObjectUnfitError, ChoiceError, TablePlaneError,
                              UnreachableTargetError)):  # fmt: skip
        rig, table = connected_table(config)
        recorder = Recorder(out / "recording.rrd", f"{kind}-{out.name}", rig.config.safety)
        progress = ProgressObserver(total, unit)
        try:
            yield table, recorder, progress
        finally:
            progress.close()
            recorder.close()
            rig.disconnect()


def collect_priors_job(
    config: Path, out: Path, pushes: int, resume: bool = False, seed: int = 0,
    nominal_mount: bool = False, pick: list[tuple[float, float]] | None = None,
) -> tuple[SessionLog, Path]:  # fmt: skip
    """A recorded prior-push session in `out` (resumed with `resume`) on the object at the
    table point `pick[0]` (needed when several are on the table), with the pieces at its
    further points joined to it; its log and recording."""
    rig_config = load_rig_config(config)
    meta = session_meta(rig_config, nominal_mount)
    prepare_session(out, "priors", resume)  # refuse before the rig moves
    with recorded_rig(rig_config, out, "priors", pushes, "prior pushes") as (
        table, recorder, progress,
    ):  # fmt: skip

        def resumed(log: Any) -> None:
            replay(log, recorder, PRIOR)
            if log.records:
                progress.start(len(log.pushes(PRIOR)[0]), int(log.meta["pushes"]))

        if pick:
            points = [np.asarray(p, dtype=float) for p in pick]
            table.choose(points[0], join=points[1:])
        log = collect_priors_session(table, out, pushes, resume, seed, [recorder, progress],
                                     meta, before=resumed)  # fmt: skip
    return log, recorder.path


def trial_job(
    config: Path,
    priors_dir: Path,
    out: Path,
    target: str | None,
    distance: float,
    planner: str,
    max_steps: int,
    threshold: float,
    checkpoint: Path | None = None,
    resume: bool = False,
    seed: int = 0,
    model: str | None = None,
    nominal_mount: bool = False,
    model_std: Path | None = None,
    heading_threshold_deg: float = 10.0,
) -> dict[str, Any]:
    """A recorded planning trial in `out` from the priors in `priors_dir`; its result
    (`model_std`: the physics model's std constants, from `calibrate model-std`)."""
    from pushbot.model.loader import load_predictor
    from pushbot.planning.planner import DEFAULT_CONFIG

    rig_config = load_rig_config(config)
    meta = session_meta(rig_config, nominal_mount)
    priors = open_priors(priors_dir)
    predictor = load_predictor(model, checkpoint, model_std)  # a bad file: nothing made yet
    prepare_session(out, "trial", resume)
    settings = replace(DEFAULT_CONFIG, max_steps=max_steps, threshold_m=threshold,
                       heading_threshold_deg=heading_threshold_deg)  # fmt: skip
    with recorded_rig(rig_config, out, "trial", max_steps, "trial pushes") as (
        table, recorder, progress,
    ):  # fmt: skip

        def resumed(log: Any) -> None:
            replay(priors, recorder, PRIOR)
            recorder.start_trial(len(priors.pushes(PRIOR)[0]))
            replay(log, recorder, PLAN)
            if log.records:
                progress.start(len(log.pushes(PLAN)[0]), max_steps)

        _, trial = trial_session(table, predictor, priors_dir, out, target, distance, planner,
                                 settings, resume, seed, [recorder, progress], before=resumed,
                                 meta=meta)  # fmt: skip
    return {
        "success": trial.success,
        "pushes": trial.steps,
        "final_error_m": trial.distance,
        **trial_summary(trial),
        "identified": trial.mechanics(),
        "recording": str(recorder.path),
    }


def trial_summary(trial: Any) -> dict[str, Any]:
    """A trial's target and what it asked, for `--json`: the target (x, y[, θ rad]), its
    heading in degrees, the final heading error, both thresholds and the planner used."""
    heading = trial.heading_error
    return {
        "target": trial.target.tolist(),
        "target_heading_deg": float(np.degrees(trial.target[2])) if len(trial.target) > 2
        else None,
        "final_heading_error_deg": None if heading is None else float(np.degrees(abs(heading))),
        "threshold_m": trial.config.threshold_m,
        "heading_threshold_deg": trial.config.heading_threshold_deg,
        "planner": trial.kind,
    }


def check_trial_target(config: Path, target: str) -> None:
    """Refuse a `--target` of the wrong format or outside the workspace before anything connects."""
    from pushbot.sessions.targets import parse_target

    limits = load_rig_config(config).safety
    parse_target(target, limits.workspace_min, limits.workspace_max)
