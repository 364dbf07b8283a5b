"""The recorded sessions as whole jobs on a rig from its config, as `collect-priors` and `trial`
run them: the rig connected, the recording and a progress bar beside the log, a resumed session's
recording rebuilt first, and everything closed whatever happens."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from pushbot.planning.rig_table import RigTable
from pushbot.rig.build import build_rig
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


def connected_table(config: Path) -> tuple[Any, RigTable]:
    """The rig of `config`, connected, and its table."""
    rig = build_rig(config)
    rig.connect()
    return rig, RigTable(rig)


def collect_priors_job(
    config: Path, out: Path, pushes: int, resume: bool = False, seed: int = 0
) -> tuple[SessionLog, Path]:
    """A recorded prior-push session in `out` (resumed with `resume`); its log and recording."""
    prepare_session(out, "priors", resume)  # refuse before the rig moves
    rig, table = connected_table(config)
    recorder = Recorder(out / "recording.rrd", f"priors-{out.name}", rig.config.safety)
    progress = ProgressObserver(pushes, "prior pushes")

    def resumed(log: Any) -> None:
        replay(log, recorder, PRIOR)
        if log.records:
            progress.start(len(log.pushes(PRIOR)[0]), int(log.meta["pushes"]))

    try:
        log = collect_priors_session(table, out, pushes, resume, seed, [recorder, progress],
                                     {"config": str(config)}, before=resumed)  # fmt: skip
    finally:
        progress.close()
        recorder.close()
        rig.disconnect()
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
) -> dict[str, Any]:
    """A recorded planning trial in `out` from the priors in `priors_dir`; its result."""
    from pushbot.model.predictors import load_predictor
    from pushbot.planning.planner import DEFAULT_CONFIG

    priors = open_priors(priors_dir)
    predictor = load_predictor(model, checkpoint)  # a bad file or name: nothing made yet
    prepare_session(out, "trial", resume)
    settings = replace(DEFAULT_CONFIG, max_steps=max_steps, threshold_m=threshold)
    rig, table = connected_table(config)
    recorder = Recorder(out / "recording.rrd", f"trial-{out.name}", rig.config.safety)
    progress = ProgressObserver(max_steps, "trial pushes")

    def resumed(log: Any) -> None:
        replay(priors, recorder, PRIOR)
        recorder.start_trial(len(priors.pushes(PRIOR)[0]))
        replay(log, recorder, PLAN)
        if log.records:
            progress.start(len(log.pushes(PLAN)[0]), max_steps)

    try:
        _, trial = trial_session(table, predictor, priors_dir, out, target, distance, planner,
                                 settings, resume, seed, [recorder, progress],
                                 before=resumed)  # fmt: skip
    finally:
        progress.close()
        recorder.close()
        rig.disconnect()
    return {
        "success": trial.success,
        "pushes": trial.steps,
        "final_error_m": trial.distance,
        "target": trial.target.tolist(),
        "identified": trial.mechanics(),
        "recording": str(recorder.path),
    }


def check_trial_target(config: Path, target: str) -> None:
    """Refuse a `--target` of the wrong format or outside the workspace before anything connects."""
    from pushbot.rig.build import load_rig_config
    from pushbot.sessions.targets import parse_target

    limits = load_rig_config(config).safety
    parse_target(target, limits.workspace_min, limits.workspace_max)
