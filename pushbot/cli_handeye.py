"""`pushbot calibrate handeye`: collect board views with the rig's arm and camera, solve, save."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction
SIM_BOARD = "chessboard:9x6:0.015"


def register(cmds: Subparsers, formatter: type) -> None:
    from calibration.handeye import METHODS

    handeye = cmds.add_parser(
        "handeye",
        help="where the camera sits: on the arm (eye in hand) or in the cell (eye to hand)",
        formatter_class=formatter,
        description="Move the arm (through the safety layer) to --poses poses around its home, "
        "detect the board in each camera frame, solve with OpenCV's calibrateHandEye, refine on "
        "the corners' reprojection errors, and report how consistently the board's pose comes "
        "out (mm, degrees). On a simulated rig a chessboard is laid on the table under the "
        "camera and the true mount is known, so the error against it is reported too. On a real "
        "rig, place the board flat under the camera's home view first. The rig's config then "
        "uses the result through camera.handeye: FILE.",
        epilog="examples:\n  pushbot calibrate handeye --config configs/sim.yaml --out "
        "calib/handeye.yaml\n  pushbot calibrate handeye --config configs/lab.yaml --board "
        "chessboard:9x6:0.025 --board-thickness 0.003 --poses 15 --out calib/handeye.yaml",
    )
    handeye.add_argument("--config", type=Path, required=True, help="rig YAML")
    handeye.add_argument("--poses", type=int, default=12, help="arm poses to view the board from")
    handeye.add_argument("--method", choices=sorted(METHODS), default="daniilidis",
                         help="OpenCV's solver that starts the refinement")  # fmt: skip
    handeye.add_argument("--board", default=SIM_BOARD, help="board spec (see calibrate intrinsics)")
    handeye.add_argument("--board-thickness", type=float, default=0.0,
                         help="the board's top above the table, m (real rigs; the simulated "
                         "board's is known)")  # fmt: skip
    handeye.add_argument("--intrinsics", type=Path,
                         help="intrinsics calibration (default: the camera's own)")  # fmt: skip
    handeye.add_argument("--seed", type=int, default=0, help="for the poses")
    handeye.add_argument("--out", type=Path, required=True, help="calibration YAML to write")
    handeye.add_argument("--json", action="store_true", help="print the report as JSON")
    handeye.set_defaults(run=_handeye)


def _handeye(args: argparse.Namespace) -> int:
    report = run_handeye(args.config, args.out, args.board, args.poses, args.seed, args.method,
                         args.board_thickness, args.intrinsics, progress=not args.json)  # fmt: skip
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    setup, r, skipped = report["setup"], report["residuals"], report["skipped"]
    frame_name = next(k for k in report if k.startswith("T_"))
    print(f"{setup}: {frame_name} xyz {np.round(report['xyz_mm'], 2).tolist()} mm, "
          f"rpy {np.round(report['rpy_deg'], 2).tolist()}° from {r['views']} views "
          f"({len(skipped)} poses without the board)")  # fmt: skip
    print(f"board pose consistency: {r['board_translation_mean_mm']:.2f} mm mean, "
          f"{r['board_translation_max_mm']:.2f} mm max; {r['board_rotation_mean_deg']:.3f}° mean, "
          f"{r['board_rotation_max_deg']:.3f}° max; "
          f"reprojection {r['reprojection_rms_px']:.3f} px")  # fmt: skip
    if "true_mount_error_mm" in r:
        print(f"against the simulated true mount: {r['true_mount_error_mm']:.3f} mm, "
              f"{r['true_mount_error_deg']:.4f}°")  # fmt: skip
    print(f"wrote {args.out}")
    return 0


def run_handeye(
    config: Path,
    out: Path,
    board_spec: str = SIM_BOARD,
    poses: int = 12,
    seed: int = 0,
    method: str = "daniilidis",
    board_thickness: float = 0.0,
    intrinsics_path: Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Eye-in-hand calibration on the rig of `config`, written to `out`; the report."""
    from calibration.board import Board
    from calibration.files import (
        HandEyeCalibration,
        check_output_file,
        load_intrinsics,
        now,
        save_handeye,
    )
    from calibration.handeye import angle_deg, collect_views, solve_handeye, viewing_poses
    from pushbot.rig import build_rig

    if not 4 <= poses <= 100:
        raise InvalidInputError("--poses must be within 4..100")
    if not 0 <= seed < 2**32:
        raise InvalidInputError("--seed must be within 0..2^32-1")
    if not 0 <= board_thickness <= 0.05:  # also refuses nan
        raise InvalidInputError("--board-thickness must be within 0..0.05 m")
    board = Board.parse(board_spec)
    check_output_file(out)
    rig = build_rig(config, use_handeye=False)  # the file may be the one being made
    if rig.config.camera.mount != "arm":
        raise InvalidInputError(
            "calibrate handeye does eye in hand (camera.mount: arm). Eye to hand needs the board "
            "held by the tool and tool rotations about more than one axis, which an xArm 5 "
            "cannot make; calibration.handeye.solve_handeye solves it for arms that can"
        )
    setup = "eye_in_hand"
    with rig:
        size = (rig.config.camera.width, rig.config.camera.height)
        intrinsics = load_intrinsics(intrinsics_path, size).intrinsics if intrinsics_path else None
        board_height = rig.config.safety.table_z + board_thickness
        if rig.scene is not None:
            board_height = _lay_sim_board(rig, board)
        rig.pusher.home()
        poses = viewing_poses(rig.pusher.home_pose, poses, seed)
        views, skipped = collect_views(rig.camera, rig.pusher, poses, board, intrinsics,
                                       progress=progress)  # fmt: skip
        rig.pusher.home()
        k = intrinsics or rig.camera.read().intrinsics
    result = solve_handeye(views, k, setup, method, board_height)
    residuals = dict(result.residuals, skipped_poses=len(skipped))
    truth = rig.config.camera.T_mount_camera.matrix()
    if rig.scene is not None:  # the simulated mount is known: how close did we get?
        residuals["true_mount_error_mm"] = float(
            np.linalg.norm(result.transform[:3, 3] - truth[:3, 3]) * 1000
        )
        residuals["true_mount_error_deg"] = angle_deg(result.transform[:3, :3], truth[:3, :3])
    calibration = HandEyeCalibration(setup, result.transform, size, result.method, residuals, now())
    save_handeye(out, calibration)
    report = {
        "setup": setup,
        calibration.frame_name: result.transform.tolist(),
        "xyz_mm": (result.transform[:3, 3] * 1000).tolist(),
        "rpy_deg": _rpy_deg(result.transform),
        "method": result.method,
        "residuals": residuals,
        "skipped": {str(i): why for i, why in skipped.items()},
        "out": str(out),
    }
    return report


def _lay_sim_board(rig: Any, board: Any) -> float:
    """Clear the table and lay the board where the camera looks from home; its top's height."""
    from sim_backend.sim_board import add_chessboard

    if board.kind != "chessboard":
        raise InvalidInputError("the simulated rig renders chessboards only")
    rig.scene.world.set_pose(np.array([2.0, 2.0, 0.0]))  # the object, off the table
    T = rig.pusher.home_pose.matrix() @ rig.config.camera.T_mount_camera.matrix()
    origin, axis = T[:3, 3], T[:3, 2]
    hit = origin + axis * ((rig.config.safety.table_z - origin[2]) / axis[2])
    return add_chessboard(rig.scene, board.cols, board.rows, board.square, (hit[0], hit[1]), 0.0)


def _rpy_deg(T: np.ndarray) -> list[float]:
    from hardware.types import matrix_rpy

    return [math.degrees(a) for a in matrix_rpy(T[:3, :3])]
