"""CLI commands for the rig's devices: `hw check` (one frame, the tool pose) and `hw move`."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

Subparsers = Any  # argparse's private _SubParsersAction


def register(groups: Subparsers, formatter: type) -> None:
    hw = groups.add_parser(
        "hw",
        help="check and move the rig's devices",
        formatter_class=formatter,
        description="The rig's camera and pusher, as configured in a rig YAML (configs/*.yaml).",
        epilog="examples:\n  pushbot hw check --config configs/sim.yaml\n"
        "  pushbot hw move --config configs/sim.yaml --to 0.40 0.05 0.15",
    )
    cmds = hw.add_subparsers(dest="command", required=True, metavar="COMMAND")
    check = cmds.add_parser(
        "check",
        help="connect, read one frame, report intrinsics, depth and the tool pose",
        formatter_class=formatter,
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
        formatter_class=formatter,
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


def check_report(config_path: Path, move: bool = False) -> dict[str, Any]:
    """What `hw check` reports: camera (resolution, intrinsics, depth) and pusher (tool pose)."""
    from pushbot.rig import build_rig

    rig = build_rig(config_path)
    with rig:
        frame = rig.camera.read(timeout=rig.config.camera.timeout_s)
        if move:
            rig.pusher.home()
        k = frame.intrinsics
        return {
            "config": str(config_path),
            "camera": {
                "type": rig.config.camera.type,
                "width": k.width,
                "height": k.height,
                "fx": k.fx,
                "fy": k.fy,
                "cx": k.cx,
                "cy": k.cy,
                "distortion_model": k.distortion_model,
                "distortion": list(k.distortion),
                "frame_number": frame.frame_number,
                "depth": frame.depth_stats(),
                "pose_known": frame.T_base_camera is not None,
            },
            "pusher": {
                "type": rig.config.pusher.type,
                "tool_pose": rig.pusher.tool_pose().as_dict(),
                "estopped": rig.pusher.estopped,
                "moved": move,
            },
        }


def _check(args: argparse.Namespace) -> int:
    report = check_report(args.config, move=args.move)
    if args.json:
        print(json.dumps(report, indent=2))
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
    from hardware.types import ToolPose
    from pushbot.rig import build_rig

    rig = build_rig(args.config)
    target = ToolPose.pointing_down(*args.to, yaw=math.radians(args.yaw))
    try:
        rig.pusher.connect()
        speed = rig.pusher.travel_speed if args.speed is None else args.speed
        rig.pusher.move_to(target, speed)
        reached = rig.pusher.tool_pose().as_dict()
    finally:
        rig.disconnect()
    if args.json:
        print(json.dumps({"target": target.as_dict(), "tool_pose": reached}, indent=2))
    else:
        print(f"moved: tool at ({reached['x_m']:.4f}, {reached['y_m']:.4f}, "
              f"{reached['z_m']:.4f}) m, yaw {reached['yaw_deg']:.1f}°")  # fmt: skip
    return 0
