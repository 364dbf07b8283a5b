"""`pushbot evaluate prediction | perception | planning`: accuracy, every model or planner on the
same tuples or trials."""

from __future__ import annotations

import argparse
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import (
    Formatter,
    Subparsers,
    add_group,
    check_positive,
    output_file,
    write_json,
    write_report,
)
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    from pushbot.model.catalogue import PLANNER_NAMES, REFERENCE_NAMES

    cmds = add_group(groups, "evaluate", "accuracy evaluations")
    pred = cmds.add_parser(
        "prediction",
        help="Table 3: prediction errors of models on the same tuples",
        formatter_class=Formatter,
        description="Translation (mm) and rotation (deg) errors over the 5th-95th percentile, "
        "the dataset's mean |translation| and |rotation|, and the fraction of errors within "
        "1 and 2 predicted std. Without --checkpoints, the shipped checkpoint. Shapes from "
        "--polygon files count as test shapes.",
        epilog="examples:\n  pushbot evaluate prediction --data data/simpush --models "
        "knn,prior_mean --split test --json report.json --markdown report.md\n"
        "  pushbot evaluate prediction --sessions runs/session1 runs/session2 --draws 5 "
        "--markdown sessions.md   (a rig's recorded pushes, the paper's §5.4)",
    )
    source = pred.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", type=Path, help="a SimPush dataset directory")
    source.add_argument("--sessions", type=Path, nargs="+", metavar="DIR",
                        help="recorded sessions (collect-priors, trial), one object each: per "
                        "session --draws draws of 12 pushes as priors, the rest as tests, every "
                        "model (physics, hybrid, anp, knn, prior_mean) on the same draws; with "
                        "the simulator's truth, also the error against it and perception's")
    pred.add_argument("--draws", type=int, default=5,
                      help="with --sessions: draws of the priors per session")  # fmt: skip
    pred.add_argument("--poses", choices=("measured", "true"), default="measured",
                      help="with --sessions: perception's poses, or the simulator's true ones "
                      "(the same pushes on exact poses)")  # fmt: skip
    pred.add_argument("--checkpoints", type=Path, nargs="+",
                      help="checkpoint files (with --sessions: scored beside the shipped ones)")
    pred.add_argument("--model-std", type=Path, metavar="FILE",
                      help="with --sessions: the physics model's std constants from "
                      "`calibrate model-std` (default: the train split's)")  # fmt: skip
    pred.add_argument("--models", default="knn,prior_mean",
                      help=f"reference models, comma-separated ({', '.join(REFERENCE_NAMES)}); "
                      "'none' for none")  # fmt: skip
    pred.add_argument("--split", choices=("train", "test", "all"), default="test")
    pred.add_argument("--part", choices=("all", "validation"), default="all",
                      help="validation: only the configurations training holds out (to choose "
                      "between models without the test shapes)")  # fmt: skip
    pred.add_argument("--tuples-per-config", type=int, default=50)
    pred.add_argument("--seed", type=int, default=0)
    pred.add_argument("--json", type=output_file, help="write the report as JSON here")
    pred.add_argument("--markdown", type=output_file, help="write the table as Markdown here")
    pred.add_argument("--no-progress", action="store_true")
    pred.set_defaults(run=_prediction)

    perception = cmds.add_parser(
        "perception",
        help="calibration and mask accuracy on the real recordings",
        formatter_class=Formatter,
        description="Intrinsics from the 25 real chessboard images against OpenCV's reference "
        "calibration of them, and image-space masks of the 10 real overhead RGB-D frames "
        "against the source's masks (IoU): tuned on tabletop_depth, scored on "
        "clutter_primesense (never tuned on), with colour and depth only, and leave-one-out "
        "over all 10; the sets ship in tests/data/real. Instances: is each object found as one? "
        "On 210 simulated RGB-D scenes with exact instance labels (thin, notched, multi-height, "
        "two-colour, depth-broken and touching objects; tuned on seeds 0-59, scored on "
        "1000-1149) and on the real single-object frames (one object each).",
        epilog="examples:\n  pushbot evaluate perception --figure docs/perception-masks.png "
        "--instances-figure docs/perception-instances.png\n"
        "  pushbot evaluate perception --json",
    )
    perception.add_argument(
        "--data", type=Path, help="the real recordings (default: tests/data/real)"
    )
    perception.add_argument("--json", action="store_true")
    perception.add_argument("--no-scenes", action="store_true",
                            help="leave out the simulated instance set (about 1 minute)")
    perception.add_argument("--instances-figure", type=output_file, metavar="PNG",
                            help="also draw held-out simulated scenes where an object was not "
                            "found whole (white: the true objects, colours: those found)")
    perception.add_argument("--figure", type=output_file, metavar="PNG",
                            help="also draw every frame's masks against the source's (white: "
                            "both, magenta: ours only, green: theirs only)")  # fmt: skip
    perception.set_defaults(run=_perception)

    tip = cmds.add_parser(
        "tipping",
        help="how often SimPush pushes tip the object, with and without the tip stops",
        formatter_class=Formatter,
        description="Samples the SimPush protocol (every library shape x --configs of its 200 "
        "configurations x --pushes of its 180 pushes) and simulates each push twice: with the "
        "dataset's settings and without their tip stops. Reports the pushes that tilted the "
        "object past 10° (tipped), the largest tilt, and how much the stops changed the outcome "
        "of the pushes that did not tip (docs/simulator.md).",
        epilog="example:\n  pushbot evaluate tipping --configs 3 --pushes 10 --workers 2 "
        "--json benchmarks/tipping.json",
    )
    tip.add_argument("--configs", type=int, default=3, help="configurations per shape")
    tip.add_argument("--pushes", type=int, default=10, help="pushes per configuration")
    tip.add_argument("--seed", type=int, default=7, help="for the sample")
    tip.add_argument("--workers", type=int, default=1)
    tip.add_argument("--json", type=output_file, dest="json_out", help="write the report here")
    tip.set_defaults(run=_tipping)

    plan = cmds.add_parser(
        "planning",
        help="Table 7: push objects to targets 300 mm away, every planner on the same trials",
        formatter_class=Formatter,
        description="The protocol of §5.5.1 in the pybullet stand-in: objects x property "
        "configurations x target directions; 12 prior pushes, then up to --max-steps pushes to "
        "a target --distance away. Planners: proposed (Eq. 6), baseline (its first term), "
        "oracle (the proposed cost on the simulator's true outcomes), proposed_update (adds "
        "each executed push to the priors), lookahead (a beam search over sequences of pushes: "
        "pose targets, other objects in the way). Tasks: position (the paper's), pose (and a "
        "random heading, within --heading-threshold), obstacles (another object half-way along "
        "the straight path, placed after the priors; touching it fails the trial). "
        f"Known planners: {', '.join(PLANNER_NAMES)}.",
        epilog="examples:\n  pushbot evaluate planning --objects test --configs 2 --targets 2 "
        "--workers 2 --update-priors --json planning.json --markdown planning.md "
        "--plot fig15.png\n"
        "  pushbot evaluate planning --task pose --planners lookahead,proposed --workers 2 "
        "--json pose.json\n"
        "  pushbot evaluate planning --task obstacles --planners lookahead,proposed --workers 2",
    )
    plan.add_argument("--task", choices=("position", "pose", "obstacles"), default="position",
                      help="what a trial asks for (see above)")
    plan.add_argument("--planners",
                      help="comma-separated (default: proposed,baseline,oracle for the position "
                      "task, lookahead,proposed for the others)")  # fmt: skip
    plan.add_argument("--update-priors", action="store_true",
                      help="also run proposed_update: the proposed planner adding every executed "
                      "push to its priors and refreshing the map")  # fmt: skip
    plan.add_argument("--objects", help="planning (the paper's 10), test, all, or NAME,NAME,... "
                      "(default: planning)")  # fmt: skip
    plan.add_argument("--polygon", type=Path, action="append", default=[],
                      help="a polygon file's object (repeatable)")  # fmt: skip
    plan.add_argument("--configs", type=int, default=2, help="property configurations per object")
    plan.add_argument("--targets", type=int, default=2, help="target directions per configuration")
    plan.add_argument("--distance", type=float, default=0.3, help="m from the object to its target")
    plan.add_argument("--max-steps", type=int,
                      help="pushes allowed (default: 14 for position, 20 for pose and obstacles)")
    plan.add_argument("--threshold", type=float, default=0.03, help="success radius, m")
    plan.add_argument("--heading-threshold", type=float, default=10.0,
                      help="pose task: the heading must be within this too, deg")
    plan.add_argument("--checkpoint", type=Path,
                      help="a network checkpoint (default: none, the physics model)")
    plan.add_argument("--model", help="'physics' (the quasi-static model identified from the "
                      "priors, no checkpoint), or the model the checkpoint must hold")  # fmt: skip
    plan.add_argument("--workers", type=int, default=1)
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--json", type=output_file, dest="json_out", help="write the report here")
    plan.add_argument("--markdown", type=output_file, help="write Table 7 here")
    plan.add_argument(
        "--plot", type=output_file, help="write the accumulated-movement box plots here"
    )
    plan.set_defaults(run=_planning)


def _prediction(args: argparse.Namespace) -> int:
    from pushbot.eval.prediction import evaluate_prediction, markdown_table

    if args.sessions:
        return _session_prediction(args)

    if args.model_std is not None:
        raise InvalidInputError("--model-std is for --sessions (the SimPush evaluation scores "
                                "the train split's constants)")  # fmt: skip
    refs = [] if args.models.strip() == "none" else [m for m in args.models.split(",") if m]
    check_positive(args.tuples_per_config, "--tuples-per-config")
    if args.part == "validation" and args.split != "train":
        raise InvalidInputError("--part validation needs --split train (the configurations "
                                "training holds out are of the train shapes)")  # fmt: skip
    report = evaluate_prediction(
        args.data, args.checkpoints or [None], refs, args.split, args.tuples_per_config,
        args.seed, progress=not args.no_progress, part=args.part,
    )  # fmt: skip
    return _report(args, report, markdown_table(report))


def _report(args: argparse.Namespace, report: dict, table: str) -> int:
    """Write the report to --json and its table to --markdown, where asked; print the table."""
    if args.json:
        write_report(args.json, strict_json(report) + "\n")
    if args.markdown:
        write_report(args.markdown, table)
    print(table, end="")
    return 0


def _session_prediction(args: argparse.Namespace) -> int:
    from pushbot.eval.session_prediction import evaluate_sessions, load_models, markdown_table
    from pushbot_base.progress import progress_bar

    check_positive(args.draws, "--draws")
    bar = progress_bar(total=len(args.sessions) * args.draws, desc="session draws",
                       enabled=not args.no_progress)  # fmt: skip
    try:
        models = load_models(checkpoints=args.checkpoints, model_std=args.model_std)
        report = evaluate_sessions(args.sessions, args.draws, args.seed, models, bar=bar,
                                   poses=args.poses)  # fmt: skip
    finally:
        bar.close()
    return _report(args, report, markdown_table(report))


def _perception(args: argparse.Namespace) -> int:
    from pushbot.eval.perception import DEFAULT_DATA, evaluate_perception

    result = evaluate_perception(args.data or DEFAULT_DATA, not args.no_scenes)
    if args.figure:
        from pushbot.eval.perception import mask_figure

        mask_figure(args.data or DEFAULT_DATA, args.figure)
    if args.instances_figure and "sim_held_out" in result["instances"]:
        from pushbot.eval.instances import instance_figure

        instance_figure(args.instances_figure, result["instances"]["sim_held_out"]["not_whole"])
    if args.json:
        print(strict_json(result))
        return 0
    intr, masks = result["intrinsics"], result["masks"]
    errors = ", ".join(f"{k} {v:.3f}%" for k, v in intr["error_percent"].items())
    print(f"intrinsics ({intr['used']}/{intr['images']} images): RMS {intr['rms_px']:.3f} px; "
          f"vs reference: {errors} (target < 0.5%, RMS < 0.3 px)")  # fmt: skip
    print(f"image-mask IoU (the union of the objects found vs the source's masks). "
          f"{masks['protocol']}")  # fmt: skip
    targets = masks["targets"]["held_out"]
    for mode in ("colour_and_depth", "depth_only"):
        for split in ("tuned_on", "held_out"):
            scored = masks[mode][split]
            frames = ", ".join(f"{f['frame']}: {f['iou']:.3f} ({f['objects']} obj)"
                               for f in scored["frames"])  # fmt: skip
            aim = (f" (target mean >= {targets['mean_iou']}, min >= {targets['min_iou']})"
                   if split == "held_out" and mode == "colour_and_depth" else "")  # fmt: skip
            print(f"  {mode.replace('_', ' ')}, {split.replace('_', ' ')}: mean "
                  f"{scored['mean_iou']:.3f}, min {scored['min_iou']:.3f}{aim}; {frames}")
    loo = masks["leave_one_out"]
    print(f"  leave-one-out over all {len(loo['frames'])} frames (colour parameters chosen on "
          f"the other 9): mean {loo['mean_iou']:.3f}, min {loo['min_iou']:.3f}")
    _print_instances(result["instances"])
    return 0


def _print_instances(instances: dict) -> None:
    targets = instances["targets"]
    print(f"instances (found whole: IoU >= {instances['whole_iou']} with one object found). "
          f"{instances['protocol']}")  # fmt: skip
    for split in ("sim_tuned_on", "sim_held_out"):
        if split not in instances:
            continue
        r = instances[split]
        kinds = ", ".join(f"{k} {v['found_whole']}/{v['objects']}" for k, v in r["by_kind"].items())
        aim = f" (target >= {targets['sim_found_whole']:.0%})" if split == "sim_held_out" else ""
        print(f"  simulated, {split[4:].replace('_', ' ')} ({r['scenes']} scenes): "
              f"{r['objects_found']} found for {r['objects_true']} objects, "
              f"{r['found_whole_fraction']:.1%} whole{aim}, {r['over_split']} over-split, "
              f"{r['under_split']} under-split; {kinds}")
    real = instances["real_single"]
    frames = ", ".join(f"{f['frame']}: {f['objects']} obj, IoU {f['iou']:.3f}"
                       for f in real["frames"])  # fmt: skip
    print(f"  real single-object frames: {real['found_as_one']}/{len(real['frames'])} found as "
          f"one, chosen object's IoU mean {real['mean_iou']:.3f}, min {real['min_iou']:.3f} "
          f"(target every one as one, mean >= {targets['real_single_mean_iou']}, min >= "
          f"{targets['real_single_min_iou']}); {frames}")


def _planning(args: argparse.Namespace) -> int:
    from pushbot.eval.planning import (
        Protocol,
        evaluate_planning,
        markdown_table,
        movement_plot,
        with_config,
    )
    from sim_backend.shapes import shapes_with_polygons

    if args.max_steps is None:
        from pushbot.planning.planner import DEFAULT_CONFIG, POSE_MAX_STEPS

        args.max_steps = DEFAULT_CONFIG.max_steps if args.task == "position" else POSE_MAX_STEPS
    if args.planners is None:
        args.planners = ("proposed,baseline,oracle" if args.task == "position"
                         else "lookahead,proposed")  # fmt: skip
    if not 0.5 <= args.heading_threshold <= 180:
        raise InvalidInputError("--heading-threshold must be within 0.5..180 degrees")
    counts = {"--configs": args.configs, "--targets": args.targets,
              "--max-steps": args.max_steps, "--workers": args.workers}  # fmt: skip
    for name, value in counts.items():
        if value < 1:
            raise InvalidInputError(f"{name} must be at least 1")
    if not (0.05 <= args.distance <= 1.0 and 0.005 <= args.threshold < args.distance):
        raise InvalidInputError(
            "needs 0.05 <= --distance <= 1 m and 5 mm <= --threshold < distance"
        )
    shapes = shapes_with_polygons(args.objects, args.polygon, "planning")
    planners = tuple(p for p in args.planners.split(",") if p)
    if args.update_priors and "proposed_update" not in planners:
        planners += ("proposed_update",)
    protocol = with_config(
        Protocol(
            tuple(shapes),
            planners,
            args.configs,
            args.targets,
            args.distance,
            args.seed,
            args.checkpoint,
            model=args.model,
            task=args.task,
        ),  # fmt: skip
        max_steps=args.max_steps,
        threshold_m=args.threshold,
        heading_threshold_deg=args.heading_threshold,
    )
    from pushbot.model.loader import load_predictor

    load_predictor(args.model, args.checkpoint)  # refuse a bad file or name before any trial
    report = evaluate_planning(protocol, workers=args.workers, progress=True)
    if args.json_out:
        write_json(args.json_out, report)
    if args.markdown:
        write_report(args.markdown, markdown_table(report))
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        movement_plot(report, args.plot)
    print(markdown_table(report), end="")
    if report["protocol"]["trials_without_room_for_an_obstacle"]:
        print(f"{report['protocol']['trials_without_room_for_an_obstacle']} trials left out: "
              "the object too big for another object to fit between it and its target")
    return 0


def _tipping(args: argparse.Namespace) -> int:
    from pushbot.eval.tipping import evaluate_tipping

    if not (1 <= args.configs <= 200 and 1 <= args.pushes <= 180 and args.workers >= 1):
        raise InvalidInputError("needs 1 <= --configs <= 200, 1 <= --pushes <= 180, --workers >= 1")
    report = evaluate_tipping(args.configs, args.pushes, args.seed, args.workers)
    if args.json_out:
        write_json(args.json_out, report)
    n = report["protocol"]["pushes"]
    for name, v in report["variants"].items():
        print(f"{name:9s} tipped {v['tipped']} of {n} pushes, largest tilt "
              f"{v['max_tilt_deg']:.1f}°, median {v['median_tilt_deg']:.2f}°")  # fmt: skip
    for part, c in report["change_of_untipped_outcomes"].items():
        if c["pushes"]:
            print(
                f"stops' change ({part}, {c['pushes']} pushes): median {c['median_mm']:.2f} mm "
                f"{c['median_deg']:.2f}°, mean {c['mean_mm']:.2f} mm {c['mean_deg']:.2f}°"
            )
    return 0
