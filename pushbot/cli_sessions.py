"""CLI commands for recorded sessions: `collect-priors`, `trial` and `review`."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import urllib.parse
from dataclasses import replace
from pathlib import Path
from typing import Any

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction


def register(groups: Subparsers, formatter: type) -> None:
    collect = groups.add_parser(
        "collect-priors",
        help="a recorded prior-push session on a rig (resumable)",
        formatter_class=formatter,
        description="Perceive the object and make N prior pushes (random contour points, "
        "U(-60°, 60°) from the normal, 3 cm), through the safety layer. Every push is recorded "
        "as it happens (frames, masks, action, measured outcome) in DIR, with a rerun recording "
        "DIR/recording.rrd. A killed or faulted session continues with --resume, losing no push "
        "and repeating none. Exit code 3: a device fault stopped it.",
        epilog="examples:\n  pushbot collect-priors --config configs/sim.yaml --out runs/session1\n"
        "  pushbot collect-priors --config configs/sim.yaml --out runs/session1 --resume",
    )
    collect.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    collect.add_argument("--out", type=Path, required=True, help="the session directory")
    collect.add_argument("--pushes", type=int, default=12)
    collect.add_argument("--resume", action="store_true", help="continue the session in --out")
    collect.add_argument("--seed", type=int, default=0, help="for the pushes' points and angles")
    collect.set_defaults(run=_collect)

    trial = groups.add_parser(
        "trial",
        help="a recorded planning trial from a session's priors (resumable)",
        formatter_class=formatter,
        description="Push the object to a target with the planner, from the prior pushes of "
        "a collect-priors session, until within --threshold or --max-steps pushes. Recorded "
        "like the priors, in --out (default PRIORS/trial), with DIR/recording.rrd.",
        epilog="examples:\n  pushbot trial --config configs/sim.yaml --priors runs/session1 "
        "--target 0.30,0.12\n  pushbot trial --config configs/sim.yaml --priors runs/session1 "
        "--distance 0.2 --planner baseline --out runs/session1/trial-baseline",
    )
    trial.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    trial.add_argument("--priors", type=Path, required=True, help="a collect-priors directory")
    trial.add_argument("--out", type=Path, help="the trial directory (default PRIORS/trial)")
    trial.add_argument("--target", help="X,Y in the table frame, m (default: --distance away)")
    trial.add_argument(
        "--distance",
        type=float,
        default=0.3,
        help="without --target: a target this far, inside the workspace",
    )
    trial.add_argument("--planner", default="proposed", help="proposed, baseline")
    trial.add_argument("--max-steps", type=int, default=14)
    trial.add_argument("--threshold", type=float, default=0.03, help="success radius, m")
    trial.add_argument("--checkpoint", type=Path, help="default: the shipped checkpoint")
    trial.add_argument("--resume", action="store_true")
    trial.add_argument("--seed", type=int, default=0)
    trial.add_argument("--json", type=Path, dest="json_out", help="write the result here")
    trial.set_defaults(run=_trial)

    review = groups.add_parser(
        "review",
        help="open a .rrd recording in the rerun viewer, or print its pushes",
        formatter_class=formatter,
        epilog="examples:\n  pushbot review runs/session1/recording.rrd\n"
        "  pushbot review runs/session1/trial/recording.rrd --summary\n"
        "  pushbot review runs/demo-0/demo.rrd --web --port 9090",
    )
    review.add_argument("recording", type=Path)
    review.add_argument(
        "--summary", action="store_true", help="print a table of the pushes (no viewer)"
    )
    review.add_argument("--json", action="store_true", help="with --summary: JSON rows")
    review.add_argument(
        "--web",
        action="store_true",
        help="serve rerun's web viewer instead of opening the native one "
        "(for a machine without a display; open the URL it prints)",
    )
    review.add_argument("--port", type=int, default=9090, help="with --web: the viewer's port")
    review.set_defaults(run=_review)


def check_seed(seed: int) -> None:
    if not 0 <= seed < 2**32:
        raise InvalidInputError("--seed must be within 0..2^32-1")


def _connected_table(config: Path) -> tuple[Any, Any]:
    from pushbot.planning_trial import RigTable
    from pushbot.rig import build_rig

    rig = build_rig(config)
    rig.connect()
    return rig, RigTable(rig)


def _collect(args: argparse.Namespace) -> int:
    from pushbot.recording import Recorder, replay
    from pushbot.sessions import PRIOR, ProgressObserver, collect_priors_session, prepare_session

    if not 1 <= args.pushes <= 100:
        raise InvalidInputError("--pushes must be within 1..100")
    check_seed(args.seed)
    prepare_session(args.out, "priors", args.resume)  # refuse before the rig moves
    rig, table = _connected_table(args.config)
    recorder = Recorder(args.out / "recording.rrd", f"priors-{args.out.name}",
                        rig.config.safety)  # fmt: skip
    progress = ProgressObserver(args.pushes, "prior pushes")

    def resumed(log: Any) -> None:
        replay(log, recorder, PRIOR)
        if log.records:
            progress.start(len(log.pushes(PRIOR)[0]), int(log.meta["pushes"]))

    try:
        log = collect_priors_session(table, args.out, args.pushes, args.resume, args.seed,
                                     [recorder, progress], {"config": str(args.config)},
                                     before=resumed)  # fmt: skip
    finally:
        progress.close()
        recorder.close()
        rig.disconnect()
    done, _ = log.pushes(PRIOR)
    interrupted = sum(bool(r.get("interrupted")) for r in done)
    print(f"{len(done)} prior pushes in {args.out} ({interrupted} interrupted)")
    print(f"recording: {recorder.path}")
    return 0


def _trial(args: argparse.Namespace) -> int:
    from pushbot.affordance import AffordancePredictor
    from pushbot.planner import DEFAULT_CONFIG
    from pushbot.recording import Recorder, replay
    from pushbot.sessions import (
        PLAN,
        PRIOR,
        ProgressObserver,
        open_priors,
        prepare_session,
        trial_session,
    )

    if args.planner not in ("proposed", "baseline"):
        raise InvalidInputError(
            "--planner must be proposed or baseline (the oracle needs the "
            "simulator's true outcomes)"
        )
    if not 1 <= args.max_steps <= 100 or not 0.005 <= args.threshold <= 0.2:
        raise InvalidInputError("needs 1 <= --max-steps <= 100 and 0.005 <= --threshold <= 0.2")
    out = args.out or args.priors / "trial"
    check_seed(args.seed)
    if not 0.02 <= args.distance <= 1.0:  # also refuses nan
        raise InvalidInputError("--distance must be within 0.02..1 m")
    if args.target is not None:  # the format and the workspace, before anything connects
        from hardware.config import load_rig_config
        from pushbot.sessions import parse_target

        limits = load_rig_config(args.config).safety
        parse_target(args.target, limits.workspace_min, limits.workspace_max)
    priors = open_priors(args.priors)
    prepare_session(out, "trial", args.resume)
    predictor = AffordancePredictor.from_checkpoint(args.checkpoint)
    config = replace(DEFAULT_CONFIG, max_steps=args.max_steps, threshold_m=args.threshold)
    rig, table = _connected_table(args.config)
    recorder = Recorder(out / "recording.rrd", f"trial-{out.name}", rig.config.safety)
    progress = ProgressObserver(args.max_steps, "trial pushes")

    def resumed(log: Any) -> None:
        replay(priors, recorder, PRIOR)
        recorder.start_trial(len(priors.pushes(PRIOR)[0]))
        replay(log, recorder, PLAN)
        if log.records:
            progress.start(len(log.pushes(PLAN)[0]), args.max_steps)

    try:
        log, trial = trial_session(table, predictor, args.priors, out, args.target,
                                   args.distance, args.planner, config, args.resume, args.seed,
                                   [recorder, progress], before=resumed)  # fmt: skip
    finally:
        progress.close()
        recorder.close()
        rig.disconnect()
    result = {
        "success": trial.success,
        "pushes": trial.steps,
        "final_error_m": trial.distance,
        "target": trial.target.tolist(),
        "recording": str(recorder.path),
    }
    if args.json_out:
        from sim_backend.simpush import atomic_write

        atomic_write(args.json_out, lambda p: Path(p).write_text(json.dumps(result, indent=2)))
    word = "reached" if trial.success else "did not reach"
    print(f"{word} the target in {trial.steps} pushes; {trial.distance * 1000:.0f} mm from it")
    print(f"recording: {recorder.path}")
    return 0


def _review(args: argparse.Namespace) -> int:
    from pushbot.recording import read_summary, summary_table

    rows = read_summary(args.recording)  # also refuses a missing or broken file
    if args.summary:
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            print(summary_table(rows))
            print(f"{len(rows)} pushes in {args.recording}")
        return 0
    viewer = [sys.executable, "-m", "rerun", str(args.recording)]
    if args.web:
        if not 1 <= args.port <= 65534:
            raise InvalidInputError("--port must be within 1..65534")
        grpc = args.port + 1
        viewer[3:3] = ["--serve-web", "--web-viewer-port", str(args.port), "--port", str(grpc)]
        proxy = urllib.parse.quote(f"rerun+http://localhost:{grpc}/proxy", safe="")
        print(f"rerun web viewer: http://127.0.0.1:{args.port}?url={proxy} (Ctrl-C to stop)")
    else:
        print(f"opening the rerun viewer: {' '.join(viewer)}")
    # its own process group: rerun's launcher starts the viewer as a child of its own, and
    # Ctrl-C here must stop both
    child = subprocess.Popen(viewer, start_new_session=True)
    try:
        return child.wait()
    except KeyboardInterrupt:
        os.killpg(child.pid, signal.SIGTERM)
        child.wait()
        return 0
