"""`pushbot calibrate intrinsics | handeye | model-std`: the camera's intrinsics, where it sits, and
the physics model's std from a rig's own sessions."""

from __future__ import annotations

import argparse
import glob
from pathlib import Path

from hardware.errors import InvalidInputError
from pushbot.cli.common import Formatter, Subparsers, add_group, check_positive, output_file_in_run
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    from calibration.board import SPEC_HELP
    from pushbot.rig import SIM_BOARD

    cmds = add_group(
        groups,
        "calibrate",
        "camera intrinsics and hand-eye calibration",
        epilog="examples:\n  pushbot calibrate intrinsics --images 'shots/*.jpg' --board "
        "chessboard:9x6:0.025 --out calib/intrinsics.yaml\n  pushbot calibrate handeye "
        "--config configs/sim.yaml --out calib/handeye.yaml",
    )
    intr = cmds.add_parser(
        "intrinsics",
        help="intrinsics from images of a chessboard or ChArUco board",
        formatter_class=Formatter,
        description="Detect the board in every image, calibrate (OpenCV, 5-parameter distortion) "
        "on those where it was found, and report the RMS and per-image reprojection errors and "
        f"the rejected images with the reason. Board: {SPEC_HELP}.",
        epilog="example:\n  pushbot calibrate intrinsics --images 'tests/data/real/chessboard_9x6/"
        "*.jpg' --board chessboard:9x6:0.025 --out calib/intrinsics.yaml --json",
    )
    intr.add_argument("--images", required=True, help="glob of the board images (quote it)")
    intr.add_argument("--board", required=True, help="board spec")
    intr.add_argument("--out", type=Path, required=True, help="calibration YAML to write")
    intr.add_argument("--json", action="store_true", help="print the report as JSON")
    intr.set_defaults(run=_calibrate_intrinsics)

    from calibration.handeye import METHODS

    handeye = cmds.add_parser(
        "handeye",
        help="where the camera sits: on the arm (eye in hand) or in the cell (eye to hand)",
        formatter_class=Formatter,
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

    std = cmds.add_parser(
        "model-std",
        help="the physics model's std constants from a rig's own sessions",
        formatter_class=Formatter,
        description="The physics model has nothing to train; what a lab can fit to its own "
        "pushes is how far its predictions stray, the std the planner weighs them by. On each "
        "session's --draws draws of 12 priors (as `evaluate prediction --sessions`), the "
        "constants are chosen so that 60-76% of the test pushes' errors fall within 1 std "
        "and 90-98% within 2. The report gives the coverage of the shipped constants and of "
        "the chosen ones, on the sessions themselves and leaving each session out. `trial "
        "--model-std FILE` and `evaluate prediction --sessions ... --model-std FILE` use them.",
        epilog="example:\n  pushbot calibrate model-std --sessions runs/mug-felt runs/box-felt "
        "--out calib/model-std.json",
    )
    std.add_argument("--sessions", type=Path, nargs="+", required=True, metavar="DIR")
    std.add_argument("--out", type=output_file_in_run, required=True,
                     help="the std file (JSON) to write")
    std.add_argument("--draws", type=int, default=5, help="draws of the priors per session")
    std.add_argument("--seed", type=int, default=0)
    std.add_argument("--json", action="store_true", help="print the report as JSON")
    std.add_argument("--no-progress", action="store_true")
    std.set_defaults(run=_model_std)


def _calibrate_intrinsics(args: argparse.Namespace) -> int:
    from calibration.board import Board
    from calibration.files import check_output_file, save_intrinsics
    from calibration.intrinsics import calibrate_intrinsics

    board = Board.parse(args.board)
    check_output_file(args.out)
    paths = sorted(Path(p) for p in glob.glob(args.images))
    if not paths:
        raise InvalidInputError(f"no files match {args.images!r}")
    result = calibrate_intrinsics(paths, board, progress=not args.json)
    save_intrinsics(args.out, result.calibration(board))
    report = result.report() | {"out": str(args.out)}
    if args.json:
        print(strict_json(report))
        return 0
    k = result.intrinsics
    print(f"{len(result.per_image_px)} images used, {len(result.rejected)} rejected; "
          f"RMS reprojection error {result.rms_px:.3f} px")  # fmt: skip
    print(f"fx {k.fx:.2f}  fy {k.fy:.2f}  cx {k.cx:.2f}  cy {k.cy:.2f} px ({k.width}x{k.height})")
    worst = sorted(result.per_image_px.items(), key=lambda kv: -kv[1])[:3]
    print("worst images: " + ", ".join(f"{n} {e:.3f} px" for n, e in worst))
    for name, reason in result.rejected.items():
        print(f"rejected {name}: {reason}")
    print(f"wrote {args.out}")
    return 0


def _handeye(args: argparse.Namespace) -> int:
    import numpy as np

    from pushbot.rig.handeye import run_handeye

    report = run_handeye(args.config, args.out, args.board, args.poses, args.seed, args.method,
                         args.board_thickness, args.intrinsics, progress=not args.json)  # fmt: skip
    if args.json:
        print(strict_json(report))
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


def _model_std(args: argparse.Namespace) -> int:
    from pushbot.eval.session_std import calibrate_from_sessions
    from pushbot_base.progress import progress_bar

    check_positive(args.draws, "--draws")
    bar = progress_bar(total=len(args.sessions) * args.draws, desc="session draws",
                       enabled=not args.no_progress)  # fmt: skip
    try:
        report = calibrate_from_sessions(args.sessions, args.out, args.draws, args.seed, bar)
    finally:
        bar.close()
    if args.json:
        print(strict_json(report))
        return 0
    print(f"{report['test_pushes']} test pushes of {len(report['sessions'])} sessions")
    for which in ("shipped", "chosen"):
        r = report[which]
        c = r["constants"]
        print(f"{which:8s} residual {c['residual']}, relative {c['relative']}, floor "
              f"{[round(v, 5) for v in c['floor']]}: within 1σ {r['within_1sigma']:.2f}, "
              f"2σ {r['within_2sigma']:.2f}")  # fmt: skip
    if "leave_one_session_out" in report:
        lo = report["leave_one_session_out"]
        print(f"leaving each session out: shipped {lo['shipped']['within_1sigma']:.2f} / "
              f"{lo['shipped']['within_2sigma']:.2f}, chosen {lo['chosen']['within_1sigma']:.2f}"
              f" / {lo['chosen']['within_2sigma']:.2f} (within 1σ / 2σ)")  # fmt: skip
    print(f"written: {args.out}")
    return 0
