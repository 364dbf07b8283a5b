"""`pushbot dataset generate | info | physics`: SimPush shards, what a dataset holds, and the
physics fits `hybrid` trains on."""

from __future__ import annotations

import argparse
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import Formatter, Subparsers, add_group, output_dir
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    cmds = add_group(groups, "dataset", "SimPush dataset generation and inspection")
    gen = cmds.add_parser(
        "generate",
        help="generate (or finish) a SimPush dataset",
        formatter_class=Formatter,
        description="Algorithm 1 for every (shape, configuration): one Parquet shard each. "
        "Re-running with the same arguments completes the missing shards only.",
        epilog="example:\n  pushbot dataset generate --out data/simpush --shapes train "
        "--configs 4 --workers 2",
    )
    gen.add_argument("--out", type=output_dir, required=True, help="dataset directory")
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
    gen.set_defaults(run=_generate)

    info = cmds.add_parser(
        "info",
        help="summarise a dataset",
        formatter_class=Formatter,
        epilog="example:\n  pushbot dataset info data/simpush --json",
    )
    info.add_argument("directory", type=Path)
    info.add_argument("--json", action="store_true")
    info.set_defaults(run=_info)

    phys = cmds.add_parser(
        "physics",
        help="fit the physics model to tuples of every shard (what `hybrid` trains on)",
        formatter_class=Formatter,
        description="Draws --tuples sets of 30 pushes per shard, fits the physics model to each "
        "set's 12 priors and stores the prediction of all 30 in DIR/physics/<shape>/<config>.npz. "
        "Re-running skips the shards already fitted.",
        epilog="example:\n  pushbot dataset physics --data data/simpush --tuples 20 --workers 2",
    )
    phys.add_argument("--data", type=Path, required=True, help="dataset directory")
    phys.add_argument("--split", choices=("train", "test", "all"), default="all")
    phys.add_argument("--tuples", type=int, default=20, help="tuples per shard")
    phys.add_argument("--workers", type=int, default=1)
    phys.add_argument("--seed", type=int, default=0)
    phys.add_argument("--no-progress", action="store_true")
    phys.set_defaults(run=_physics)

    imp = cmds.add_parser(
        "import",
        help="a rig's recorded sessions of one object as SimPush shards",
        formatter_class=Formatter,
        description="Each session (collect-priors or trial, at least 30 completed pushes) becomes "
        "one shard of object --name: every push re-expressed on the object as the session's "
        "first view saw it, its outcome the measured pose change in the object's frame, the "
        "mask that view's; the rig config is named in the manifest, properties are NaN. "
        "`evaluate prediction --data DIR --split all` and `train --data DIR` read the result. "
        "Sessions of another object are refused; an --out of earlier imports gains the object.",
        epilog="example:\n  pushbot dataset import runs/mug-felt runs/mug-wood --name mug "
        "--out data/lab",
    )
    imp.add_argument("sessions", type=Path, nargs="+", metavar="SESSION")
    imp.add_argument("--out", type=output_dir, required=True, help="dataset directory")
    imp.add_argument("--name", help="the object's name (default: the first session's folder)")
    imp.add_argument("--split", choices=("train", "test"), default="train",
                     help="the split its shards belong to (default: train)")
    imp.add_argument("--drop-interrupted", action="store_true",
                     help="leave out pushes interrupted without an outcome (else refused)")
    imp.set_defaults(run=_import)


def _generate(args: argparse.Namespace) -> int:
    from sim_backend.shapes import shapes_with_polygons
    from sim_backend.simpush import GenerationPlan, generate

    shapes = shapes_with_polygons(args.shapes, args.polygon, "all")
    names = [s.name for s in shapes]
    if len(set(names)) != len(names):
        repeated = sorted({n for n in names if names.count(n) > 1})
        raise InvalidInputError(f"shape names must be unique; repeated: {repeated}")
    plan = GenerationPlan(out=args.out, shapes=shapes, configs=args.configs, seed=args.seed)
    manifest = generate(
        plan, workers=args.workers, backend=args.backend, progress=not args.no_progress
    )
    pushes = sum(s["pushes"] for s in manifest["shards"].values())
    print(f"{args.out}: {len(manifest['shards'])} shards, {pushes} pushes")
    return 0


def _info(args: argparse.Namespace) -> int:
    from sim_backend.shards import dataset_info

    info = dataset_info(args.directory)
    if args.json:
        print(strict_json(info))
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
    if info["tipped_pushes"] is None:
        print("tipped pushes    unknown (not recorded: a format-1 dataset, or imported sessions)")
    else:
        print(f"tipped pushes    {info['tipped_pushes']} (largest tilt "
              f"{info['max_tilt_deg'] or 0:.1f}°; over 10° counts as tipped)")  # fmt: skip
    print(f"disk size        {info['disk_bytes'] / 1e6:.2f} MB")
    return 0


def _physics(args: argparse.Namespace) -> int:
    from pushbot.model.physics_features import build_cache

    if not (1 <= args.tuples <= 1000 and args.workers >= 1):
        raise InvalidInputError("needs 1 <= --tuples <= 1000 and --workers >= 1")
    counts = build_cache(args.data, args.split, args.tuples, args.seed, args.workers,
                         progress=not args.no_progress)  # fmt: skip
    print(f"{args.data}: physics fits made for {counts['made']} shards, {counts['kept']} kept")
    return 0


def _import(args: argparse.Namespace) -> int:
    from pushbot.sessions.dataset_import import import_sessions

    manifest = import_sessions(args.sessions, args.out, args.name, args.split,
                               args.drop_interrupted)  # fmt: skip
    name = args.name or args.sessions[0].name
    shards = [e for e in manifest["shards"].values() if e["shape"] == name]
    print(f"{args.out}: object {name!r}, {len(shards)} shards, "
          f"{sum(e['pushes'] for e in shards)} pushes ({args.split} split)")
    return 0
