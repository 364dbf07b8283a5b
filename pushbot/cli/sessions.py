"""`pushbot collect-priors | trial | review`: recorded sessions on a rig and their recordings."""

from __future__ import annotations

import argparse
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import (
    NOMINAL_MOUNT_HELP,
    Formatter,
    Subparsers,
    check_pushes,
    check_seed,
    output_dir,
    output_file,
    table_point,
    write_json,
)
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    collect = groups.add_parser(
        "collect-priors",
        help="a recorded prior-push session on a rig (resumable)",
        formatter_class=Formatter,
        description="Perceive the object and make N prior pushes (random contour points, "
        "U(-60°, 60°) from the normal, 3 cm), through the safety layer. Every push is recorded "
        "as it happens (frames, masks, action, measured outcome) in DIR, with a rerun recording "
        "DIR/recording.rrd. A killed or faulted session continues with --resume, losing no push "
        "and repeating none. Exit code 3: a device fault stopped it.",
        epilog="examples:\n  pushbot collect-priors --config configs/sim.yaml --out runs/session1\n"
        "  pushbot collect-priors --config lab.yaml --out runs/session2 --pick 0.42,0.05\n"
        "  pushbot collect-priors --config lab.yaml --out runs/session3 --pick 0.42,0.05 "
        "--pick 0.45,0.08   (the piece at the second point is part of the same object)\n"
        "  pushbot collect-priors --config configs/sim.yaml --out runs/session1 --resume",
    )
    collect.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    collect.add_argument("--out", type=Path, required=True, help="the session directory")
    collect.add_argument("--pushes", type=int, default=12)
    collect.add_argument("--resume", action="store_true", help="continue the session in --out")
    collect.add_argument("--seed", type=int, default=0, help="for the pushes' points and angles")
    collect.add_argument("--nominal-mount", action="store_true", help=NOMINAL_MOUNT_HELP)
    collect.add_argument("--pick", type=table_point, metavar="X,Y", action="append",
                         help="with several objects on the table: push the one at this "
                         "table-frame point, m (a trial then tracks the same object); given "
                         "again, the pieces at the further points are joined to it")  # fmt: skip
    collect.set_defaults(run=_collect, advice=lambda a: _advice(a.out, a.resume))

    trial = groups.add_parser(
        "trial",
        help="a recorded planning trial from a session's priors (resumable)",
        formatter_class=Formatter,
        description="Push the object to a target with the planner, from the prior pushes of "
        "a collect-priors session, until within --threshold or --max-steps pushes. Recorded "
        "like the priors, in --out (default PRIORS/trial), with DIR/recording.rrd.",
        epilog="examples:\n  pushbot trial --config configs/sim.yaml --priors runs/session1 "
        "--target 0.30,0.12\n  pushbot trial --config configs/sim.yaml --priors runs/session1 "
        "--target 0.30,0.12,90   (and turned to a heading of 90 deg)\n"
        "  pushbot trial --config configs/sim.yaml --priors runs/session1 "
        "--distance 0.2 --planner baseline --out runs/session1/trial-baseline",
    )
    trial.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    trial.add_argument("--priors", type=Path, required=True, help="a collect-priors directory")
    trial.add_argument("--out", type=Path, help="the trial directory (default PRIORS/trial)")
    trial.add_argument("--target", help="X,Y in the table frame, m, or X,Y,DEG: also the "
                       "heading to end at, deg (the object's tracked θ: its principal axis at "
                       "the first look, turned with it); default: --distance away")
    trial.add_argument(
        "--distance",
        type=float,
        default=0.3,
        help="without --target: a target this far, inside the workspace",
    )
    trial.add_argument("--planner", default="auto",
                       help="auto (lookahead for a pose target or with other objects on the "
                       "table, else proposed), proposed, baseline, lookahead")  # fmt: skip
    trial.add_argument("--max-steps", type=int,
                       help="pushes allowed (default: 14; 20 for a pose target)")
    trial.add_argument("--threshold", type=float, default=0.03, help="success radius, m")
    trial.add_argument("--heading-threshold", type=float, default=10.0,
                       help="a pose target's heading must be within this too, deg")
    trial.add_argument("--checkpoint", type=Path,
                       help="a network checkpoint (default: none, the physics model)")
    trial.add_argument("--model", help="'physics' (identified from the priors, no checkpoint), "
                       "or the model the checkpoint must hold")  # fmt: skip
    trial.add_argument("--model-std", type=Path, metavar="FILE",
                       help="the physics model's std constants from `calibrate model-std` "
                       "(default: the train split's)")  # fmt: skip
    trial.add_argument("--resume", action="store_true")
    trial.add_argument("--seed", type=int, default=0)
    trial.add_argument("--json", type=output_file, dest="json_out", help="write the result here")
    trial.add_argument("--nominal-mount", action="store_true", help=NOMINAL_MOUNT_HELP)
    trial.set_defaults(run=_trial, advice=lambda a: _advice(a.out or a.priors / "trial", a.resume))

    review = groups.add_parser(
        "review",
        help="open a .rrd recording in the rerun viewer, or print its pushes",
        formatter_class=Formatter,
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
    review.add_argument("--host", default="127.0.0.1",
                        help="the address rerun's servers listen on (default 127.0.0.1: this "
                        "machine only)")  # fmt: skip
    review.set_defaults(run=_review)

    export = groups.add_parser(
        "export",
        help="recorded sessions as a LeRobot-layout dataset (Parquet + JSON)",
        formatter_class=Formatter,
        description="One episode a session, one frame a push: the colour and depth views before "
        "it (PNG images in the row), the top-down mask, the object's pose before and after, the "
        "action (pusher start and end), the outcome in the object's frame, the simulator's true "
        "poses where recorded. LeRobot's v2.1 layout (meta/info.json, episodes.jsonl, "
        "tasks.jsonl, data/chunk-000/episode_000000.parquet); docs/export.md gives the schema. "
        "--out must be new or empty.",
        epilog="example:\n  pushbot export runs/session1 runs/session2 --format lerobot --out "
        "exports/lab-pushes",
    )
    export.add_argument("sessions", type=Path, nargs="+", metavar="SESSION")
    export.add_argument("--format", choices=("lerobot",), default="lerobot")
    export.add_argument("--out", type=output_dir, required=True, help="the dataset directory")
    export.add_argument("--no-progress", action="store_true")
    export.set_defaults(run=_export)


def _advice(out: Path, resume: bool) -> str:
    """How an interrupted session continues: once its directory holds it, only with --resume
    (the same command without it is refused)."""
    from pushbot.sessions.log import META_FILE

    if resume or not (out / META_FILE).is_file():
        return "re-run the same command to continue"
    return "re-run it with --resume to continue"


def _collect(args: argparse.Namespace) -> int:
    from pushbot.sessions.jobs import collect_priors_job
    from pushbot.sessions.runners import PRIOR

    check_pushes(args.pushes)
    check_seed(args.seed)
    log, recording = collect_priors_job(args.config, args.out, args.pushes, args.resume, args.seed,
                                        args.nominal_mount, args.pick)  # fmt: skip
    done, _ = log.pushes(PRIOR)
    interrupted = sum(bool(r.get("interrupted")) for r in done)
    print(f"{len(done)} prior pushes in {args.out} ({interrupted} interrupted)")
    print(f"recording: {recording}")
    return 0


def _trial(args: argparse.Namespace) -> int:
    from pushbot.model.catalogue import TRIAL_PLANNERS
    from pushbot.sessions.jobs import check_trial_target, trial_job

    if args.planner not in TRIAL_PLANNERS:
        raise InvalidInputError(
            f"--planner must be one of {', '.join(TRIAL_PLANNERS)} (the oracle needs the "
            "simulator's true outcomes)"
        )
    if args.max_steps is None:
        from pushbot.planning.planner import DEFAULT_CONFIG, POSE_MAX_STEPS

        pose = bool(args.target) and args.target.count(",") == 2
        args.max_steps = POSE_MAX_STEPS if pose else DEFAULT_CONFIG.max_steps
    if not 1 <= args.max_steps <= 100 or not 0.005 <= args.threshold <= 0.2:
        raise InvalidInputError("needs 1 <= --max-steps <= 100 and 0.005 <= --threshold <= 0.2")
    if not 0.5 <= args.heading_threshold <= 180:
        raise InvalidInputError("--heading-threshold must be within 0.5..180 degrees")
    out = args.out or args.priors / "trial"
    check_seed(args.seed)
    if not 0.02 <= args.distance <= 1.0:  # also refuses nan
        raise InvalidInputError("--distance must be within 0.02..1 m")
    if args.target is not None:
        check_trial_target(args.config, args.target)
    result = trial_job(args.config, args.priors, out, args.target, args.distance, args.planner,
                       args.max_steps, args.threshold, args.checkpoint, args.resume,
                       args.seed, args.model, args.nominal_mount, args.model_std,
                       args.heading_threshold)  # fmt: skip
    if args.json_out:
        write_json(args.json_out, result)
    word = "reached" if result["success"] else "did not reach"
    heading = result["final_heading_error_deg"]
    turned = "" if heading is None else f", {heading:.1f}° from its heading"
    print(f"{word} the target in {result['pushes']} pushes ({result['planner']}); "
          f"{result['final_error_m'] * 1000:.0f} mm from it{turned}")  # fmt: skip
    if result.get("identified"):
        from pushbot.sessions.display import mechanics_text

        print(f"identified: {mechanics_text(result['identified'])}")
    print(f"recording: {result['recording']}")
    return 0


def _review(args: argparse.Namespace) -> int:
    from pushbot.sessions.recording import read_summary, summary_table
    from pushbot.sessions.viewer import open_viewer

    if args.json and not args.summary:
        raise InvalidInputError("--json prints the summary's rows: give it with --summary")
    rows = read_summary(args.recording)  # also refuses a missing or broken file
    if args.summary:
        if args.json:
            print(strict_json(rows))
        else:
            print(summary_table(rows))
            print(f"{len(rows)} pushes in {args.recording}")
        return 0
    return open_viewer(args.recording, args.web, args.port, args.host)


def _export(args: argparse.Namespace) -> int:
    from pushbot.sessions.export import export_sessions
    from pushbot_base.progress import progress_bar

    bar = progress_bar(total=len(args.sessions), desc="sessions", enabled=not args.no_progress)
    try:
        info = export_sessions(args.sessions, args.out, args.format, bar)
    finally:
        bar.close()
    print(f"{args.out}: {info['total_episodes']} episodes, {info['total_frames']} frames "
          f"({args.format} layout {info['codebase_version']})")  # fmt: skip
    return 0
