"""`pushbot sim push`: one simulated push and its outcome."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from pushbot.cli.common import Formatter, Subparsers, add_group
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    cmds = add_group(groups, "sim", "the pybullet push simulator")
    push = cmds.add_parser(
        "push",
        help="simulate one push and print its outcome",
        formatter_class=Formatter,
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
    push.add_argument("--com", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                      help="centre of mass in the object frame, m")  # fmt: skip
    push.add_argument(
        "--inertia-ratio", type=float, default=1.0,
        help="scale of the uniform-density yaw inertia: recorded only, the solver pushes a "
        "uniform plate (quasi-static pushing does not depend on it; docs/simulator.md)",
    )  # fmt: skip
    push.add_argument("--yaw", type=float, default=0.0, help="object's world yaw, degrees")
    push.add_argument("--contact", type=float, required=True,
                      help="fraction of the perimeter from vertex 0, counter-clockwise, in [0, 1)")
    push.add_argument("--direction", type=float, required=True,
                      help="degrees from the inward normal, counter-clockwise positive")
    push.add_argument("--length", type=float, default=0.03, help="push length beyond contact, m")
    push.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    push.set_defaults(run=_push)


def _push(args: argparse.Namespace) -> int:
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
        print(strict_json(result))
    else:
        d = result["delta"]
        print(
            f"{shape.name}: dx {d['x'] * 1e3:.2f} mm  dy {d['y'] * 1e3:.2f} mm  "
            f"dθ {math.degrees(d['theta']):.2f}° (object frame before the push)"
        )
    return 0
