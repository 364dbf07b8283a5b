"""CLI commands of calibration and perception: `calibrate ...`, `perceive`, `bench perception`."""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError

Subparsers = Any  # argparse's private _SubParsersAction


def register(
    groups: Subparsers, bench_cmds: Subparsers, evaluate_cmds: Subparsers, formatter: type
) -> None:
    from calibration.board import SPEC_HELP

    calibrate = groups.add_parser(
        "calibrate",
        help="camera intrinsics and hand-eye calibration",
        formatter_class=formatter,
        epilog="examples:\n  pushbot calibrate intrinsics --images 'shots/*.jpg' --board "
        "chessboard:9x6:0.025 --out calib/intrinsics.yaml\n  pushbot calibrate handeye "
        "--config configs/sim.yaml --out calib/handeye.yaml",
    )
    cmds = calibrate.add_subparsers(dest="command", required=True, metavar="COMMAND")
    intr = cmds.add_parser(
        "intrinsics",
        help="intrinsics from images of a chessboard or ChArUco board",
        formatter_class=formatter,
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

    from pushbot import cli_handeye

    cli_handeye.register(cmds, formatter)

    perceive = groups.add_parser(
        "perceive",
        help="one depth frame to the object's top-down mask, image mask and pose",
        formatter_class=formatter,
        description="Depth -> point cloud -> table frame (RANSAC plane) -> workspace crop -> "
        "points above the table -> 224x224 top-down mask at 3 mm/px (the simulator's) -> "
        "object pose (x, y, θ) in the table frame. Writes mask_topdown.png, mask_image.png "
        "(the depth image's size, 255 = object), object.json and, with --color, overlay.png.",
        epilog="example:\n  pushbot perceive --depth frame.npy --color frame.png --K 525 525 "
        "319.5 239.5 --camera-pose camera.tf --workspace 0.24 0.62 -0.3 0.3 --out out/",
    )
    perceive.add_argument("--depth", type=Path, required=True, help="(H, W) float metres, .npy")
    perceive.add_argument("--color", type=Path, help="the registered colour image (for overlay)")
    source = perceive.add_mutually_exclusive_group(required=True)
    source.add_argument("--intrinsics", type=Path, help="intrinsics calibration YAML")
    source.add_argument("--K", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                        help="pinhole intrinsics in pixels, no distortion")  # fmt: skip
    perceive.add_argument("--camera-pose", type=Path, required=True,
                          help="T_world_camera: YAML, 4 rows of 4 numbers or a .tf")  # fmt: skip
    perceive.add_argument("--workspace", type=float, nargs=4,
                          metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                          help="table-frame box to look in, m (default: 0.6 m square under the "
                          "camera)")  # fmt: skip
    perceive.add_argument("--min-height", type=float, default=0.0025,
                          help="points this far above the table are the object's, m")  # fmt: skip
    perceive.add_argument("--previous", type=Path,
                          help="the previous frame's --out directory (continuous θ)")  # fmt: skip
    perceive.add_argument("--out", type=Path, required=True, help="directory to write into")
    perceive.add_argument("--json", action="store_true", help="print object.json")
    perceive.set_defaults(run=_perceive)

    evaluate = evaluate_cmds.add_parser(
        "perception",
        help="calibration and mask accuracy on the real recordings",
        formatter_class=formatter,
        description="Intrinsics from the 25 real chessboard images against OpenCV's reference "
        "calibration of them, and image-space masks of the 5 real overhead depth frames against "
        "the source's masks (IoU); both sets ship in tests/data/real.",
        epilog="example:\n  pushbot evaluate perception --json",
    )
    evaluate.add_argument(
        "--data", type=Path, help="the real recordings (default: tests/data/real)"
    )
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(run=_evaluate)

    bench = bench_cmds.add_parser(
        "perception",
        help="time one 640x480 frame to mask and pose, vs a plain open3d pipeline",
        formatter_class=formatter,
        description="Runs the perception pipeline on the real overhead depth frames shipped in "
        "tests/data/real (or a simulated frame when absent) and, in the same process, a plain "
        "open3d pipeline (create_from_depth_image, segment_plane, crop).",
        epilog="example:\n  pushbot bench perception --json",
    )
    bench.add_argument("--repeats", type=int, default=50)
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(run=_bench)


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
        print(json.dumps(report, indent=2))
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


def _perceive(args: argparse.Namespace) -> int:
    import cv2

    from calibration.files import load_intrinsics, load_pose
    from calibration.perception import PerceptionConfig, perceive
    from calibration.tracking import RotationTracker
    from hardware.types import Intrinsics

    depth = _load_depth(args.depth)
    height, width = depth.shape[:2]
    if args.intrinsics is not None:
        intrinsics = load_intrinsics(args.intrinsics, image_size=(width, height)).intrinsics
    else:
        fx, fy, cx, cy = args.K
        finite = all(math.isfinite(v) for v in args.K)
        if not (
            finite and 1 <= fx <= 1e5 and 1 <= fy <= 1e5 and 0 <= cx < width and 0 <= cy < height
        ):
            raise InvalidInputError(
                f"--K {args.K}: needs fx, fy of 1-1e5 px and the principal point inside the "
                f"{width}x{height} depth image"
            )
        intrinsics = Intrinsics(width, height, fx, fy, cx, cy)
    T_world_camera = load_pose(args.camera_pose)
    workspace = tuple(args.workspace) if args.workspace else _default_workspace(T_world_camera)
    _check_output_dir(args.out)
    colour = None
    if args.color is not None:
        if not args.color.is_file():
            raise InvalidInputError(f"--color {args.color}: no such file")
        colour = cv2.imread(str(args.color), cv2.IMREAD_COLOR)
        if colour is None:
            raise InvalidInputError(f"{args.color}: not a readable image")
        if colour.shape[:2] != (height, width):
            raise InvalidInputError(
                f"{args.color}: {colour.shape[1]}x{colour.shape[0]}, "
                f"but the depth is {width}x{height}"
            )
    config = PerceptionConfig(workspace=workspace, min_height=args.min_height)
    result = perceive(depth, intrinsics, T_world_camera, config)
    if args.previous is not None:
        tracker = RotationTracker()
        previous_mask, previous_theta = _load_previous(args.previous)
        tracker.update(previous_mask, previous_theta)
        result.pose[2] = tracker.update(result.mask_topdown, float(result.pose[2]))
        result.stats["registration_overlap"] = tracker.last_overlap
    summary = result.summary() | {"workspace_m": list(workspace)}
    outputs = {
        "mask_topdown.png": lambda p: cv2.imwrite(p, result.mask_topdown * 255),
        "mask_image.png": lambda p: cv2.imwrite(p, result.mask_image),
        "object.json": lambda p: Path(p).write_text(json.dumps(summary, indent=2)),
    }
    if colour is not None:
        outputs["overlay.png"] = lambda p: cv2.imwrite(p, _overlay(colour, result.mask_image))
    _write_all(args.out, outputs)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        pose = summary["pose"]
        print(f"object at x {pose['x_m']:.4f} m, y {pose['y_m']:.4f} m, θ {pose['theta_deg']:.1f}° "
              f"(table frame); area {result.area_m2 * 1e4:.1f} cm²; table at world z "
              f"{summary['table_height_m']:.3f} m; wrote {args.out}/")  # fmt: skip
    return 0


def _load_depth(path: Path) -> np.ndarray:
    try:
        with open(path, "rb") as handle:
            magic = handle.read(6)
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: no such depth file") from None
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot be read ({exc.strerror})") from None
    if magic != b"\x93NUMPY":
        raise InvalidInputError(f"{path}: not a .npy depth array (save it with numpy.save)")
    try:
        depth = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: no such depth file") from None
    except (ValueError, OSError, EOFError) as exc:
        raise InvalidInputError(f"{path}: not a .npy depth array ({exc})") from None
    if not isinstance(depth, np.ndarray):
        raise InvalidInputError(f"{path}: not a .npy array (an .npz archive?); save one array")
    from calibration.pointcloud import depth_image

    try:
        return depth_image(depth)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def _default_workspace(T_world_camera: np.ndarray) -> tuple[float, float, float, float]:
    """A 0.6 m square around where the optical axis meets world z = 0 (or below the camera)."""
    origin, axis = T_world_camera[:3, 3], T_world_camera[:3, 2]
    if axis[2] < -1e-3:
        hit = origin + axis * (-origin[2] / axis[2])
    else:
        hit = origin
    return (hit[0] - 0.3, hit[0] + 0.3, hit[1] - 0.3, hit[1] + 0.3)


def _load_previous(directory: Path) -> tuple[np.ndarray, float]:
    import cv2

    if not (directory / "mask_topdown.png").is_file():
        raise InvalidInputError(f"--previous {directory}: no mask_topdown.png there")
    mask = cv2.imread(str(directory / "mask_topdown.png"), cv2.IMREAD_GRAYSCALE)
    try:
        theta = json.loads((directory / "object.json").read_text())["pose"]["theta_deg"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InvalidInputError(f"--previous {directory}: no readable object.json") from None
    if mask is None or not mask.any():
        raise InvalidInputError(f"--previous {directory}: no readable mask_topdown.png")
    return (mask > 127).astype(np.uint8), math.radians(float(theta))


def _overlay(colour: np.ndarray, mask: np.ndarray) -> np.ndarray:
    import cv2

    out = colour.copy()
    contours, _ = cv2.findContours((mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
    cv2.drawContours(out, contours, -1, (255, 0, 255), 2)
    return out


def _check_output_dir(out: Path) -> None:
    """Refuse an --out that cannot hold the outputs, before any work is done."""
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(f"--out {out}: cannot be created ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise InvalidInputError(f"--out {out}: is not writable")


PERCEIVE_OUTPUTS = ("mask_topdown.png", "mask_image.png", "object.json", "overlay.png")


def _write_all(out: Path, outputs: dict) -> None:
    """Every output to a temporary file first, then all renamed into place; a stale output of
    an earlier run that this one does not write (overlay.png without --color) is removed."""
    written: dict[Path, str] = {}
    try:
        for name, write in outputs.items():
            target = out / name
            if target.is_dir():
                raise InvalidInputError(f"{target}: is a directory")
            fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{target.stem}.", suffix=target.suffix)
            os.close(fd)
            written[target] = tmp
            if write(tmp) is False:
                raise InvalidInputError(f"{target}: could not be written")
            os.chmod(tmp, 0o644)
    except OSError as exc:
        for tmp in written.values():
            Path(tmp).unlink(missing_ok=True)
        raise InvalidInputError(f"--out {out}: cannot write ({exc.strerror})") from None
    except BaseException:
        for tmp in written.values():
            Path(tmp).unlink(missing_ok=True)
        raise
    for target, tmp in written.items():
        os.replace(tmp, target)
    for name in PERCEIVE_OUTPUTS:
        if name not in outputs:
            (out / name).unlink(missing_ok=True)


def _evaluate(args: argparse.Namespace) -> int:
    from pushbot.evaluate_perception import DEFAULT_DATA, evaluate_perception

    result = evaluate_perception(args.data or DEFAULT_DATA)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    intr, masks = result["intrinsics"], result["masks"]
    errors = ", ".join(f"{k} {v:.3f}%" for k, v in intr["error_percent"].items())
    print(f"intrinsics ({intr['used']}/{intr['images']} images): RMS {intr['rms_px']:.3f} px; "
          f"vs reference: {errors} (target < 0.5%, RMS < 0.3 px)")  # fmt: skip
    frames = ", ".join(f"{f['frame']}: {f['iou']:.3f}" for f in masks["frames"])
    print(f"image-mask IoU: {frames}; mean {masks['mean_iou']:.3f} (target >= 0.85), min "
          f"{masks['min_iou']:.3f} (target >= 0.7)")  # fmt: skip
    return 0


def _bench(args: argparse.Namespace) -> int:
    from pushbot.bench_perception import run_bench

    if args.repeats < 3:
        raise InvalidInputError("--repeats must be at least 3")
    result = run_bench(args.repeats)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"pushbot perception      {result['ms_per_frame']:.1f} ms/frame ({result['frame']})")
    print(f"  with the plane given  {result['ms_per_frame_plane_known']:.1f} ms/frame")
    print(f"plain open3d pipeline   {result['open3d_baseline_ms_per_frame']:.1f} ms/frame")
    print(f"ratio                   {result['speedup_vs_open3d']:.2f}x")
    return 0
