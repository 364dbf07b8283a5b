"""`pushbot serve | demo`: the operator's web UI on a rig, and the whole method on the stand-ins."""

from __future__ import annotations

import argparse
from pathlib import Path

from pushbot.cli.common import (
    NOMINAL_MOUNT_HELP,
    Formatter,
    Subparsers,
    check_pushes,
    check_seed,
    output_dir,
    output_file,
)

HOST_HELP = "address to serve the UI on (default 127.0.0.1: this machine only)"
PORT_HELP = "TCP port; one in use is refused"
TOKEN_HELP = (
    "the operator token that lets a page move the robot (other users see it in the process "
    "list: prefer --token-file or $PUSHBOT_TOKEN; default: a new random one, in the URL printed)"
)
TOKEN_FILE_HELP = "read the operator token from this file (one word; a newline after it is fine)"


def add_token_options(parser: argparse.ArgumentParser) -> None:
    """--token and --token-file (the environment's PUSHBOT_TOKEN is read when neither is given)."""
    parser.add_argument("--token", help=TOKEN_HELP)
    parser.add_argument("--token-file", type=Path, metavar="PATH", help=TOKEN_FILE_HELP)


def register(groups: Subparsers) -> None:
    serve = groups.add_parser(
        "serve",
        help="the live operator web UI on a rig (viser)",
        formatter_class=Formatter,
        description="Connect to the rig and serve the operator UI: the table, live point cloud, "
        "object outline and pose, pusher, target (click the table or drag it), the "
        "push-affordance heatmap, efficient actions, the next push and the pushes so far; "
        "collect priors, plan, step, run, pause, model choice and an always-visible emergency "
        "stop. Sessions and one .rrd recording go to --out. Binds 127.0.0.1 unless --host says "
        "otherwise. Anything that moves the robot needs the operator token, which the printed "
        "URL carries (viewing and the e-stop need none).",
        epilog="examples:\n  pushbot serve --config configs/sim.yaml\n"
        "  pushbot serve --config configs/lab.yaml --token-file ~/.config/pushbot/token",
    )
    serve.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    serve.add_argument("--host", default="127.0.0.1", help=HOST_HELP)
    serve.add_argument("--port", type=int, default=8080, help=PORT_HELP)
    add_token_options(serve)
    serve.add_argument("--out", type=output_dir, help="session directory (default runs/serve-TIME)")
    serve.add_argument(
        "--checkpoint",
        type=Path,
        action="append",
        default=[],
        help="another checkpoint to offer beside physics (the default) and the shipped hybrid "
        "(repeatable)",
    )
    serve.add_argument("--pushes", type=int, default=12, help="prior pushes per session")
    serve.add_argument("--nominal-mount", action="store_true", help=NOMINAL_MOUNT_HELP)
    serve.set_defaults(run=_serve)

    demo = groups.add_parser(
        "demo",
        help="the whole method on the stand-ins: calibrate, 12 priors, push to a target 30 cm away",
        formatter_class=Formatter,
        description="No hardware, no downloads: a pybullet table with an unseen test object of "
        "random properties, the simulated camera and arm, hand-eye calibration in the stand-in, "
        "the default model (physics, identified from the priors), 12 prior pushes, then planning "
        "to a target 30 cm away - live in "
        "the web UI (address printed first) and recorded to a .rrd (path printed last). "
        "--headless runs the same without the UI and prints a table of the pushes.",
        epilog="examples:\n  pushbot demo\n  pushbot demo --headless --seed 3 --json demo.json"
        "\n  pushbot demo --object cross_12 --target 0.45,0.12 --record cross.rrd"
        "\n  pushbot demo --headless --target 0.45,0.12,90   (a pose: there, turned to 90 deg)",
    )
    demo.add_argument("--headless", action="store_true", help="no web UI; a summary table")
    demo.add_argument("--seed", type=int,
                      help="object, properties, start and pushes (default: drawn at random and "
                      "printed, so that a run can be repeated)")  # fmt: skip
    which = demo.add_mutually_exclusive_group()
    which.add_argument("--object", help="a shape of the library (default: a random test shape)")
    which.add_argument("--polygon", type=Path,
                       help="a polygon file's object instead, e.g. the object.json of pushbot "
                       "perceive: a real object's twin")  # fmt: skip
    demo.add_argument("--target", help="X,Y in the table frame, m, or X,Y,DEG: also the heading "
                      "to end at, deg (default: 30 cm away, any heading)")
    demo.add_argument("--record", type=output_file, help="the .rrd to write (default OUT/demo.rrd)")
    demo.add_argument(
        "--out",
        type=Path,
        help="the run directory (default: a new runs/demo-SEED[-N] for each run)",
    )
    demo.add_argument(
        "--json",
        type=output_file,
        dest="json_out",
        help="write success, pushes, final_error_m, recording",
    )
    demo.add_argument("--host", default="127.0.0.1", help=HOST_HELP)
    demo.add_argument("--port", type=int, default=8080, help=PORT_HELP + " (the UI's)")
    add_token_options(demo)
    demo.add_argument(
        "--exit", action="store_true", help="with the UI: stop serving when the demo is done"
    )
    demo.set_defaults(run=_demo)


def _serve(args: argparse.Namespace) -> int:
    from pushbot.ui.serve import serve
    from pushbot.ui.server import check_host, check_port, operator_token

    token = operator_token(args.token, args.token_file)
    check_host(args.host)
    check_port(args.port)
    check_pushes(args.pushes)
    serve(args.config, args.host, args.port, token, args.out, args.checkpoint, args.pushes,
          args.nominal_mount)  # fmt: skip
    return 0


def _demo(args: argparse.Namespace) -> int:
    from pushbot.demo import DemoRequest, run_demo

    if args.seed is not None:
        check_seed(args.seed)
    request = DemoRequest(headless=args.headless, seed=args.seed, object=args.object,
                          polygon=args.polygon,
                          target=args.target, record=args.record, out=args.out, host=args.host,
                          port=args.port, token=args.token, token_file=args.token_file,
                          exit_when_done=args.exit,
                          json_out=args.json_out)  # fmt: skip
    run_demo(request)
    return 0
