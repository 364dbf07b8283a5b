"""The `pushbot` command line. Every user mistake is one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from hardware.errors import PushbotError, SessionFault

EXIT_USAGE = 2
#: A device fault stopped a session (its records are kept; --resume continues).
EXIT_FAULT = 3


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


class _Parser(argparse.ArgumentParser):
    """Usage mistakes in one line (argparse prints the whole usage first), exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    top = _Parser(
        prog="pushbot",
        description="Few-shot planar pushing of unknown objects: simulator, dataset, tools.",
        epilog="examples:\n  pushbot demo                 the whole method, live in the browser\n"
        "  pushbot demo --headless --json runs/demo.json\n"
        "  pushbot sim push --shape rect_10x8 --contact 0.1 --direction 20 --json",
        formatter_class=_Formatter,
    )
    groups = top.add_subparsers(dest="group", required=True, metavar="COMMAND")

    sim = groups.add_parser("sim", help="the pybullet push simulator", formatter_class=_Formatter)
    sim_cmds = sim.add_subparsers(dest="command", required=True, metavar="COMMAND")
    push = sim_cmds.add_parser(
        "push",
        help="simulate one push and print its outcome",
        formatter_class=_Formatter,
        description="Simulate one push of a library shape or a polygon file at the origin.",
        epilog="example:\n  pushbot sim push --shape l_shape_12x9 --mass 0.3 "
        "--surface-friction 0.4 "
        "--contact 0.25 --direction -30 --json",
    )
    which = push.add_mutually_exclusive_group(required=True)
    which.add_argument("--shape", help="library shape name")
    which.add_argument("--polygon", type=Path, help="JSON/YAML file with name and vertices (m)")
    push.add_argument("--mass", type=float, default=0.2, help="kg")
    push.add_argument("--surface-friction", type=float, default=0.5, help="floor friction μ_s")
    push.add_argument("--contact-friction", type=float, default=0.5, help="pusher-side μ_c")
    push.add_argument(
        "--com",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("X", "Y"),
        help="centre of mass in the object frame, m",
    )
    push.add_argument(
        "--inertia-ratio", type=float, default=1.0, help="scale of the uniform-density yaw inertia"
    )
    push.add_argument("--yaw", type=float, default=0.0, help="object's world yaw, degrees")
    push.add_argument(
        "--contact",
        type=float,
        required=True,
        help="fraction of the perimeter from vertex 0, counter-clockwise, in [0, 1)",
    )
    push.add_argument(
        "--direction",
        type=float,
        required=True,
        help="degrees from the inward normal, counter-clockwise positive",
    )
    push.add_argument("--length", type=float, default=0.03, help="push length beyond contact, m")
    push.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    push.set_defaults(run=_sim_push)

    ds = groups.add_parser(
        "dataset", help="SimPush dataset generation and inspection", formatter_class=_Formatter
    )
    ds_cmds = ds.add_subparsers(dest="command", required=True, metavar="COMMAND")
    gen = ds_cmds.add_parser(
        "generate",
        help="generate (or finish) a SimPush dataset",
        formatter_class=_Formatter,
        description="Algorithm 1 for every (shape, configuration): one Parquet shard each. "
        "Re-running with the same arguments completes the missing shards only.",
        epilog="example:\n  pushbot dataset generate --out data/simpush --shapes train "
        "--configs 4 --workers 2",
    )
    gen.add_argument("--out", type=Path, required=True, help="dataset directory")
    gen.add_argument(
        "--shapes",
        default=None,
        help="all | train | test | planning | NAME,NAME,... (default: all, or only "
        "the --polygon objects when given)",
    )
    gen.add_argument(
        "--polygon", type=Path, action="append", default=[], help="a user polygon file (repeatable)"
    )
    gen.add_argument("--configs", type=int, default=200, help="first N of each shape's 200")
    gen.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    gen.add_argument("--backend", choices=("local", "ray"), default="local")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    gen.set_defaults(run=_dataset_generate)

    info = ds_cmds.add_parser(
        "info",
        help="summarise a dataset",
        formatter_class=_Formatter,
        epilog="example:\n  pushbot dataset info data/simpush --json",
    )
    info.add_argument("directory", type=Path)
    info.add_argument("--json", action="store_true")
    info.set_defaults(run=_dataset_info)

    bench = groups.add_parser("bench", help="speed benchmarks", formatter_class=_Formatter)
    bench_cmds = bench.add_subparsers(dest="command", required=True, metavar="COMMAND")
    bsim = bench_cmds.add_parser(
        "sim",
        help="simulator pushes/s/core, vs a naive 6 mm/s 240 Hz setup, and fidelity",
        formatter_class=_Formatter,
        epilog="example:\n  pushbot bench sim --json",
    )
    bsim.add_argument(
        "--pushes", type=int, default=20, help="pushes on each of the 4 bench shapes (default 20)"
    )
    bsim.add_argument("--json", action="store_true")
    bsim.set_defaults(run=_bench_sim)

    from pushbot import cli_hw, cli_model, cli_operator, cli_perception, cli_planning, cli_sessions

    evaluate_cmds = cli_model.register(groups, bench_cmds, _Formatter)
    cli_hw.register(groups, _Formatter)
    cli_perception.register(groups, bench_cmds, evaluate_cmds, _Formatter)
    cli_planning.register(evaluate_cmds, bench_cmds, _Formatter)
    cli_sessions.register(groups, _Formatter)
    cli_operator.register(groups, _Formatter)
    return top


def _sim_push(args: argparse.Namespace) -> int:
    from sim_backend.properties import ObjectProperties
    from sim_backend.shapes import get_shape, load_polygon_file
    from sim_backend.single_push import PushRequest, outcome_json, simulate_push

    shape = get_shape(args.shape) if args.shape else load_polygon_file(args.polygon)
    props = ObjectProperties(
        mass=args.mass,
        com_x=args.com[0],
        com_y=args.com[1],
        inertia_ratio=args.inertia_ratio,
        contact_friction=args.contact_friction,
        surface_friction=args.surface_friction,
        initial_yaw=math.radians(args.yaw),
    )
    request = PushRequest(
        contact=args.contact, direction=math.radians(args.direction), length=args.length
    )
    result = outcome_json(shape, props, simulate_push(shape, props, request))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        d = result["delta"]
        print(
            f"{shape.name}: dx {d['x'] * 1e3:.2f} mm  dy {d['y'] * 1e3:.2f} mm  "
            f"dθ {math.degrees(d['theta']):.2f}° (object frame before the push)"
        )
    return 0


def _dataset_generate(args: argparse.Namespace) -> int:
    from sim_backend.shapes import load_polygon_file, select_shapes
    from sim_backend.simpush import GenerationPlan, generate

    polygons = [load_polygon_file(p) for p in args.polygon]
    spec = args.shapes if args.shapes is not None else (None if polygons else "all")
    shapes = (select_shapes(spec) if spec else []) + polygons
    names = [s.name for s in shapes]
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise _usage(f"shape names must be unique; repeated: {repeated}")
    plan = GenerationPlan(out=args.out, shapes=shapes, configs=args.configs, seed=args.seed)
    manifest = generate(
        plan, workers=args.workers, backend=args.backend, progress=not args.no_progress
    )
    pushes = sum(s["pushes"] for s in manifest["shards"].values())
    print(f"{args.out}: {len(manifest['shards'])} shards, {pushes} pushes")
    return 0


def _dataset_info(args: argparse.Namespace) -> int:
    from sim_backend.simpush import dataset_info

    info = dataset_info(args.directory)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"dataset          {info['directory']}")
    print(f"pushes           {info['pushes']}")
    print(
        f"shapes           {info['shapes']} ({', '.join(info['shape_names'][:8])}"
        f"{', ...' if info['shapes'] > 8 else ''})"
    )
    print(f"configurations   {info['configurations']}")
    print(f"mean |transl.|   {info['mean_translation_mm']:.2f} mm")
    print(f"mean |rotation|  {info['mean_rotation_deg']:.2f} deg")
    print(f"disk size        {info['disk_bytes'] / 1e6:.2f} MB")
    return 0


def _bench_sim(args: argparse.Namespace) -> int:
    from pushbot.bench_sim import run_bench

    if args.pushes < 4:
        raise _usage("--pushes must be at least 4")
    result = run_bench(pushes=args.pushes)
    if args.json:
        print(json.dumps(result, indent=2))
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
    return 0


def _usage(message: str) -> PushbotError:
    from hardware.errors import InvalidInputError

    return InvalidInputError(message)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args.run
    try:
        return run(args)
    except SessionFault as err:
        print(f"pushbot: fault: {err}", file=sys.stderr)
        return EXIT_FAULT
    except PushbotError as err:
        print(f"pushbot: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:  # a path that cannot be written or read: one line, not a traceback
        where = f": {err.filename}" if err.filename else ""
        print(f"pushbot: error: {err.strerror or err}{where}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pushbot: interrupted; re-run the same command to continue", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
