"""CLI commands of the planner: `evaluate planning` and `bench planner`."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction


def register(evaluate_cmds: Subparsers, bench_cmds: Subparsers, formatter: type) -> None:
    from pushbot.model_catalogue import PLANNER_NAMES

    plan = evaluate_cmds.add_parser(
        "planning",
        help="Table 7: push objects to targets 300 mm away, every planner on the same trials",
        formatter_class=formatter,
        description="The protocol of §5.5.1 in the pybullet stand-in: objects x property "
        "configurations x target directions; 12 prior pushes, then up to --max-steps pushes to "
        "a target --distance away. Planners: proposed (Eq. 6), baseline (its first term), "
        "oracle (the proposed cost on the simulator's true outcomes), proposed_update (adds "
        f"each executed push to the priors). Known: {', '.join(PLANNER_NAMES)}.",
        epilog="example:\n  pushbot evaluate planning --objects test --configs 2 --targets 2 "
        "--workers 2 --update-priors --json runs/planning.json --markdown runs/planning.md "
        "--plot runs/fig15.png",
    )
    plan.add_argument("--planners", default="proposed,baseline,oracle")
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
    plan.add_argument("--max-steps", type=int, default=14)
    plan.add_argument("--threshold", type=float, default=0.03, help="success radius, m")
    plan.add_argument("--checkpoint", type=Path, help="default: the shipped checkpoint")
    plan.add_argument("--workers", type=int, default=1)
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--json", type=Path, dest="json_out", help="write the report here")
    plan.add_argument("--markdown", type=Path, help="write Table 7 here")
    plan.add_argument("--plot", type=Path, help="write the accumulated-movement box plots here")
    plan.set_defaults(run=_evaluate)

    bench = bench_cmds.add_parser(
        "planner",
        help="time one planning decision (everything but the one-time affordance map)",
        formatter_class=formatter,
        epilog="example:\n  pushbot bench planner --json",
    )
    bench.add_argument("--repeats", type=int, default=200)
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(run=_bench)


def _evaluate(args: argparse.Namespace) -> int:
    from pushbot.evaluate_planning import (
        Protocol,
        evaluate_planning,
        markdown_table,
        movement_plot,
        with_config,
    )
    from sim_backend.shapes import load_polygon_file, select_shapes
    from sim_backend.simpush import atomic_write

    counts = {"--configs": args.configs, "--targets": args.targets,
              "--max-steps": args.max_steps, "--workers": args.workers}  # fmt: skip
    for name, value in counts.items():
        if value < 1:
            raise InvalidInputError(f"{name} must be at least 1")
    if not (0.05 <= args.distance <= 1.0 and 0.005 <= args.threshold < args.distance):
        raise InvalidInputError(
            "needs 0.05 <= --distance <= 1 m and 5 mm <= --threshold < distance"
        )
    polygons = [load_polygon_file(p) for p in args.polygon]
    spec = args.objects if args.objects is not None else (None if polygons else "planning")
    shapes = (select_shapes(spec) if spec else []) + polygons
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
        ),  # fmt: skip
        max_steps=args.max_steps,
        threshold_m=args.threshold,
    )
    if args.checkpoint is not None:
        from pushbot.checkpoint import load_checkpoint

        load_checkpoint(args.checkpoint)  # refuse a bad file before any trial runs
    report = evaluate_planning(protocol, workers=args.workers, progress=True)
    if args.json_out:
        atomic_write(args.json_out, lambda p: Path(p).write_text(json.dumps(report, indent=2)))
    if args.markdown:
        atomic_write(args.markdown, lambda p: Path(p).write_text(markdown_table(report)))
    if args.plot:
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        movement_plot(report, args.plot)
    print(markdown_table(report), end="")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from hardware.topdown import METRES_PER_PIXEL
    from pushbot.affordance import AffordancePredictor
    from pushbot.bench_affordance import BENCH_SHAPE, simulated_priors
    from pushbot.planner import build_map, choose

    if args.repeats < 10:
        raise InvalidInputError("--repeats must be at least 10")
    predictor = AffordancePredictor.from_checkpoint()
    priors = simulated_priors(BENCH_SHAPE, 12, 0)
    predictor.set_object(priors["mask"], METRES_PER_PIXEL, priors["starts"], priors["ends"],
                         priors["outcomes"])  # fmt: skip
    start = time.perf_counter()
    amap = build_map(predictor, priors["mask"], METRES_PER_PIXEL, (0.0, 0.0), np.zeros(3))
    map_ms = (time.perf_counter() - start) * 1000
    rng = np.random.default_rng(0)
    times = []
    for k in range(args.repeats):
        pose = np.array([0.01 * np.sin(k), 0.01 * np.cos(k), 0.1 * k])
        start = time.perf_counter()
        choose(amap, pose, np.array([0.3, 0.1]), rng)
        times.append(time.perf_counter() - start)
    result = {
        "ms_per_decision": float(np.median(times) * 1000),
        "ms_map_once": map_ms,
        "representative_actions": len(amap.angles),
        "efficient_actions": len(amap.efficient),
        "target_ms": 20.0,
        "repeats": args.repeats,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"one planning decision  {result['ms_per_decision']:.3f} ms (target <= 20 ms)")
        print(f"the affordance map     {map_ms:.1f} ms, once per object "
              f"({result['representative_actions']} actions, "
              f"{result['efficient_actions']} efficient)")  # fmt: skip
    return 0
