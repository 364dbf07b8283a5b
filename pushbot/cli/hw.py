"""`pushbot hw check | move`: the rig's devices, one frame and one guarded move."""

from __future__ import annotations

import argparse
from pathlib import Path

from pushbot.cli.common import Formatter, Subparsers
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    hw = groups.add_parser(
        "hw",
        help="check and move the rig's devices",
        formatter_class=Formatter,
        description="The rig's camera and pusher, as configured in a rig YAML (configs/*.yaml).",
        epilog="examples:\n  pushbot hw check --config configs/sim.yaml\n"
        "  pushbot hw move --config configs/sim.yaml --to 0.40 0.05 0.15",
    )
    cmds = hw.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = cmds.add_parser(
        "check",
        help="connect, read one frame, report intrinsics, depth and the tool pose",
        formatter_class=Formatter,
        description="Connect to the configured camera and pusher, read one frame and report "
        "its resolution, intrinsics and depth statistics, and the pusher's tool pose. Nothing "
        "moves unless --move is given (then the pusher goes home, through the safety layer).",
        epilog="examples:\n  pushbot hw check --config configs/sim.yaml\n"
        "  pushbot hw check --config configs/lab.yaml --json",
    )
    check.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    check.add_argument("--move", action="store_true", help="also move the pusher to home")
    check.add_argument("--json", action="store_true", help="print a JSON report")
    check.set_defaults(run=_check)

    move = cmds.add_parser(
        "move",
        help="one guarded straight move of the pusher tip",
        formatter_class=Formatter,
        description="Move the pusher tip in a straight line to X Y Z (base frame, metres), "
        "pointing down, with a yaw. The safety layer checks the target first: outside the "
        "workspace, below the table clearance or too fast, it is refused (exit 2) and nothing "
        "moves.",
        epilog="example:\n  pushbot hw move --config configs/sim.yaml --to 0.40 0.05 0.15 --yaw 30",
    )
    move.add_argument("--config", type=Path, required=True, help="rig YAML (configs/*.yaml)")
    move.add_argument("--to", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"),
                      help="target tip position in the base frame, m")  # fmt: skip
    move.add_argument("--yaw", type=float, default=0.0, help="tool yaw, degrees")
    move.add_argument("--speed", type=float, help="m/s (default: the pusher's travel speed)")
    move.add_argument("--json", action="store_true", help="print a JSON report")
    move.set_defaults(run=_move)


def _check(args: argparse.Namespace) -> int:
    from pushbot.rig.check import check_report

    report = check_report(args.config, move=args.move)
    if args.json:
        print(strict_json(report))
        return 0
    cam, pusher = report["camera"], report["pusher"]
    depth = cam["depth"]
    print(f"camera  {cam['type']}: {cam['width']}x{cam['height']}, fx {cam['fx']:.1f} "
          f"fy {cam['fy']:.1f} cx {cam['cx']:.1f} cy {cam['cy']:.1f} px, "
          f"distortion {cam['distortion_model']}")  # fmt: skip
    print(f"depth   {depth['valid_fraction'] * 100:.1f}% valid, min {depth['min_m']:.3f} m, "
          f"median {depth['median_m']:.3f} m, max {depth['max_m']:.3f} m")  # fmt: skip
    pose = pusher["tool_pose"]
    print(f"pusher  {pusher['type']}: tool at ({pose['x_m']:.4f}, {pose['y_m']:.4f}, "
          f"{pose['z_m']:.4f}) m, yaw {pose['yaw_deg']:.1f}°"
          f"{' (moved home)' if pusher['moved'] else ' (nothing moved)'}")  # fmt: skip
    return 0


def _move(args: argparse.Namespace) -> int:
    from pushbot.rig.check import move_tool

    report = move_tool(args.config, tuple(args.to), args.yaw, args.speed)
    reached = report["tool_pose"]
    if args.json:
        print(strict_json(report))
    else:
        print(f"moved: tool at ({reached['x_m']:.4f}, {reached['y_m']:.4f}, "
              f"{reached['z_m']:.4f}) m, yaw {reached['yaw_deg']:.1f}°")  # fmt: skip
    return 0
