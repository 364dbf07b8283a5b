"""`pushbot bench sim | affordance | perception | planner`: speed, measured in this process."""

from __future__ import annotations

import argparse
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import Formatter, Subparsers, add_group, check_positive
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    cmds = add_group(groups, "bench", "speed benchmarks")
    sim = cmds.add_parser(
        "sim",
        help="simulator pushes/s/core, vs a naive 6 mm/s 240 Hz setup, and fidelity",
        formatter_class=Formatter,
        epilog="example:\n  pushbot bench sim --json\n  pushbot bench sim --rest all --json",
    )
    sim.add_argument(
        "--pushes", type=int, default=20, help="pushes on each of the 4 bench shapes (default 20)"
    )
    sim.add_argument(
        "--rest", metavar="SHAPES", default="default",
        help="shapes whose every distinct-CoM configuration is settled and its tilt measured: "
        "'default' (6 shapes), 'all' (the 69, a few minutes) or NAME,NAME",
    )  # fmt: skip
    sim.add_argument(
        "--no-legacy", action="store_true",
        help="leave out the figures of the settings before dataset version 3",
    )  # fmt: skip
    sim.add_argument("--json", action="store_true")
    sim.set_defaults(run=_sim)

    aff = cmds.add_parser(
        "affordance",
        help="time one push-affordance map (500 actions from 12 priors)",
        formatter_class=Formatter,
        epilog="example:\n  pushbot bench affordance --json\n  pushbot bench affordance --model "
        "physics --json",
    )
    aff.add_argument("--checkpoint", type=Path,
                     help="a network checkpoint (default: none, the physics model)")  # fmt: skip
    aff.add_argument("--model", help="'physics' (the identified quasi-static model, no "
                     "checkpoint; also times its fit), or the model the checkpoint must hold")
    aff.add_argument("--repeats", type=int, default=20)
    aff.add_argument("--json", action="store_true")
    aff.set_defaults(run=_affordance)

    perception = cmds.add_parser(
        "perception",
        help="time one 640x480 RGB-D frame to every object's masks and pose, vs plain open3d",
        formatter_class=Formatter,
        description="Runs the perception pipeline on the 10 real overhead RGB-D frames shipped in "
        "tests/data/real (or a simulated frame when absent): with colour and depth, with the "
        "table plane given, and depth only; and, in the same process, a plain open3d pipeline "
        "(create_from_depth_image, segment_plane, crop).",
        epilog="example:\n  pushbot bench perception --json",
    )
    perception.add_argument("--repeats", type=int, default=50)
    perception.add_argument("--json", action="store_true")
    perception.set_defaults(run=_perception)

    planner = cmds.add_parser(
        "planner",
        help="time one planning decision (everything but the one-time affordance map)",
        formatter_class=Formatter,
        epilog="example:\n  pushbot bench planner --json",
    )
    planner.add_argument("--repeats", type=int, default=200)
    planner.add_argument("--json", action="store_true")
    planner.set_defaults(run=_planner)

    tr = cmds.add_parser(
        "train",
        help="training throughput: tuples/s of the tuple stream and of an optimiser step",
        formatter_class=Formatter,
        description="Streams --steps batches of the model's batch size from the first --shards "
        "shards of --data (a hybrid needs `pushbot dataset physics` first) and times one "
        "Adagrad step on each.",
        epilog="example:\n  pushbot bench train --data data/simpush --model anp --json",
    )
    tr.add_argument("--data", type=Path, required=True)
    tr.add_argument("--model", default="anp")
    tr.add_argument("--steps", type=int, default=10)
    tr.add_argument("--shards", type=int, default=8)
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(run=_train)


def _sim(args: argparse.Namespace) -> int:
    from pushbot.bench.sim import REST_SHAPES, run_bench
    from sim_backend.shapes import load_library

    if args.pushes < 4:
        raise InvalidInputError("--pushes must be at least 4")
    library = load_library()
    if args.rest == "default":
        rest = REST_SHAPES
    elif args.rest == "all":
        rest = tuple(library)
    else:
        rest = tuple(name for name in args.rest.split(",") if name)
        unknown = [name for name in rest if name not in library]
        if not rest:
            raise InvalidInputError("--rest: no shape named (default, all or NAME,NAME)")
        if unknown:
            raise InvalidInputError(f"--rest: unknown shape {unknown[0]!r}")
    result = run_bench(pushes=args.pushes, rest_shapes=rest, legacy=not args.no_legacy)
    if args.json:
        print(strict_json(result))
        return 0
    print(f"pushes/s/core (dataset settings)   {result['pushes_per_s_per_core']:.1f}")
    print(f"pushes/s/core (naive 6 mm/s 240 Hz) {result['naive_pushes_per_s_per_core']:.1f}")
    print(f"speed-up                           {result['speedup']:.2f}x")
    print(f"full dataset on this machine       {result['full_dataset_hours_this_machine']:.1f} h")
    print(
        f"vs reference: max {result['vs_reference_max_translation_mm']:.2f} mm, "
        f"{result['vs_reference_max_rotation_deg']:.2f}°"
    )
    for label, key in (("yaw spread", "yaw_spread"), ("  raw pybullet", "yaw_spread_pybullet_raw")):
        ys = result[key]
        print(
            f"{label}: dx {ys['dx_mm']:.2f} mm, dy {ys['dy_mm']:.2f} mm, dθ {ys['dtheta_deg']:.2f}°"
        )
    ls = result["limit_surface"]
    print(
        f"vs limit-surface model: {ls['mean_translation_error_mm']:.2f} mm, "
        f"{ls['mean_rotation_error_deg']:.2f}° mean error"
    )
    _print_fidelity(result["fidelity"])
    return 0


def _print_fidelity(fid: dict) -> None:
    """The issue-27 figures: today's settings, the legacy ones beside them."""
    legacy = fid.get("legacy", {})
    qs, old = fid["quasistatic"], legacy.get("quasistatic")
    print(f"vs quasi-static reference ({qs['cases']} cases; mean mm / ° (legacy), "
          "target <= 1 mm, <= 1.5°):")  # fmt: skip
    for k, row in enumerate(qs["by_ratio"]):
        was = ""
        if old:
            o = old["by_ratio"][k]
            was = f"   ({o['translation_mm']:.2f} / {o['rotation_deg']:.2f})"
        print(f"  inertia ratio {row['inertia_ratio']:<6g} {row['translation_mm']:.2f} / "
              f"{row['rotation_deg']:.2f}{was}")  # fmt: skip
    rest = fid["rest"]
    line = (f"at rest ({rest['configurations']} configurations): max tilt "
            f"{rest['max_tilt_deg']:.2f}°, {rest['within_0_5_deg']} within 0.5°")  # fmt: skip
    if "rest" in legacy:
        o = legacy["rest"]
        line += f"   (legacy {o['max_tilt_deg']:.2f}°, {o['within_0_5_deg']} within 0.5°)"
    print(line)
    worst = max(fid["hidden_state"].values(), key=lambda v: v["translation_mm"])
    print(f"hidden state (trial vs fresh copy): up to {worst['translation_mm']:.2f} mm, "
          f"{max(v['rotation_deg'] for v in fid['hidden_state'].values()):.2f}°")


def _affordance(args: argparse.Namespace) -> int:
    from pushbot.bench.affordance import run_bench

    check_positive(args.repeats, "--repeats")
    result = run_bench(args.checkpoint, repeats=args.repeats, model=args.model)
    if args.json:
        print(strict_json(result))
        return 0
    print(f"model {result['model']}, {result['actions']} actions from {result['priors']} priors")
    print(f"one map (batched)    {result['ms_per_map']:.1f} ms (target {result['target_ms']:.0f})")
    print(f"one at a time        {result['ms_per_map_one_at_a_time']:.0f} ms "
          f"({result['speedup_batched']:.1f}x slower)")  # fmt: skip
    if "fit_target_ms" in result:
        print(f"fit of the priors    {result['ms_set_object']:.0f} ms "
              f"(target {result['fit_target_ms']:.0f})")  # fmt: skip
    return 0


def _perception(args: argparse.Namespace) -> int:
    from pushbot.bench.perception import run_bench

    if args.repeats < 3:
        raise InvalidInputError("--repeats must be at least 3")
    result = run_bench(args.repeats)
    if args.json:
        print(strict_json(result))
        return 0
    print(f"pushbot perception      {result['ms_per_frame']:.1f} ms/frame ({result['frame']})")
    print(f"  with the plane given  {result['ms_per_frame_plane_known']:.1f} ms/frame")
    print(f"  depth only            {result['ms_per_frame_depth_only']:.1f} ms/frame")
    print(f"plain open3d pipeline   {result['open3d_baseline_ms_per_frame']:.1f} ms/frame")
    print(f"ratio                   {result['speedup_vs_open3d']:.2f}x")
    return 0


def _planner(args: argparse.Namespace) -> int:
    from pushbot.bench.planner import run_bench

    if args.repeats < 10:
        raise InvalidInputError("--repeats must be at least 10")
    result = run_bench(args.repeats)
    if args.json:
        print(strict_json(result))
    else:
        print(f"one planning decision  {result['ms_per_decision']:.3f} ms (target <= 20 ms)")
        for case, timing in result["lookahead"].items():
            print(f"lookahead, {case:<17} {timing['median_ms']:.1f} ms median, "
                  f"{timing['p95_ms']:.1f} ms p95, first {timing['first_ms']:.1f} ms "
                  f"(target <= {result['lookahead_target_ms']:.0f} ms)")
        print(f"the affordance map     {result['ms_map_once']:.1f} ms, once per object "
              f"({result['representative_actions']} actions, "
              f"{result['efficient_actions']} efficient)")  # fmt: skip
    return 0


def _train(args: argparse.Namespace) -> int:
    from pushbot.bench.train import run_bench
    from pushbot.model.catalogue import TRAINABLE_SUMMARIES

    if args.model not in TRAINABLE_SUMMARIES:
        raise InvalidInputError(f"unknown model {args.model!r}; one of "
                                f"{', '.join(TRAINABLE_SUMMARIES)}")  # fmt: skip
    check_positive(args.steps, "--steps")
    check_positive(args.shards, "--shards")
    result = run_bench(args.data, args.model, args.steps, args.shards)
    if args.json:
        print(strict_json(result))
        return 0
    print(f"{result['model']}: batches of {result['batch_size']}, "
          f"{result['torch_threads']} torch threads")  # fmt: skip
    print(f"tuple stream   {result['stream_tuples_per_s']:.0f} tuples/s")
    print(f"network step   {result['step_tuples_per_s']:.1f} tuples/s")
    print(f"together       {result['tuples_per_s']:.1f} tuples/s (bound by the "
          f"{result['bound_by']})")  # fmt: skip
    return 0
