"""What `pushbot hw` does with a rig's devices: a report of each, and one guarded move."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hardware.types import ToolPose
from pushbot.rig.build import build_rig


def check_report(config_path: Path, move: bool = False) -> dict[str, Any]:
    """What `hw check` reports: camera (resolution, intrinsics, depth) and pusher (tool pose)."""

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


def move_tool(
    config_path: Path, xyz: tuple[float, float, float], yaw_deg: float, speed: float | None
) -> dict[str, Any]:
    """One straight move of the tip to `xyz` (base frame, m), pointing down, through the safety
    layer (refused before anything moves when out of limits); the target and the pose reached."""
    rig = build_rig(config_path)
    target = ToolPose.pointing_down(*xyz, yaw=math.radians(yaw_deg))
    try:
        rig.pusher.connect()
        rig.pusher.move_to(target, rig.pusher.travel_speed if speed is None else speed)
        reached = rig.pusher.tool_pose().as_dict()
    finally:
        rig.disconnect()
    return {"target": target.as_dict(), "tool_pose": reached}
