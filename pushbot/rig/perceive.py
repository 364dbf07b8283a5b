"""One depth frame from files to the object's mask files (`pushbot perceive`): the frame and
its calibration read and checked, perception, continuous θ from a previous frame, and every output
written together or not at all."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hardware.errors import InvalidInputError
from pushbot_base.files import current_umask, removed_if_new, strict_json

PERCEIVE_OUTPUTS = ("mask_topdown.png", "mask_image.png", "object.json", "objects.json",
                    "objects_topdown.png", "objects_image.png", "overlay.png")  # fmt: skip


def perceive_files(
    depth_path: Path,
    camera_pose: Path,
    out: Path,
    intrinsics_path: Path | None = None,
    K: Sequence[float] | None = None,
    color_path: Path | None = None,
    workspace_box: Sequence[float] | None = None,
    min_height: float = 0.0025,
    previous: Path | None = None,
    pick: Sequence[Sequence[float]] | None = None,
    largest: bool = False,
) -> tuple[dict[str, Any], float]:
    """Perceive every object in one frame, choose one (the only one, the one at `pick`'s first
    point, with the pieces at its further points joined to it, or the `largest`) and write
    into `out`: the chosen object's mask_topdown.png, mask_image.png and object.json; every
    object's pose and outline in objects.json and their masks as label images
    (objects_topdown.png, objects_image.png: pixel value = the object's number); and
    overlay.png with a colour image, which is also used to find the objects. The summary and
    the chosen object's area (m²). Intrinsics come from a calibration file or from `K`."""
    with removed_if_new(out):  # a refused frame leaves no new --out behind
        return _perceive(depth_path, camera_pose, out, intrinsics_path, K, color_path,
                         workspace_box, min_height, previous, pick, largest)  # fmt: skip


def _perceive(
    depth_path: Path, camera_pose: Path, out: Path, intrinsics_path: Path | None,
    K: Sequence[float] | None, color_path: Path | None, workspace_box: Sequence[float] | None,
    min_height: float, previous: Path | None, pick: Sequence[Sequence[float]] | None,
    largest: bool,
) -> tuple[dict[str, Any], float]:  # fmt: skip
    import cv2

    from calibration.files import load_intrinsics, load_pose
    from calibration.outline import object_outline
    from calibration.perception import PerceptionConfig, perceive_objects
    from calibration.tracking import RotationTracker
    from hardware.types import Intrinsics

    depth = _load_depth(depth_path)
    height, width = depth.shape[:2]
    if intrinsics_path is not None:
        intrinsics = load_intrinsics(intrinsics_path, image_size=(width, height)).intrinsics
    else:
        fx, fy, cx, cy = K
        finite = all(math.isfinite(v) for v in K)
        if not (
            finite and 1 <= fx <= 1e5 and 1 <= fy <= 1e5 and 0 <= cx < width and 0 <= cy < height
        ):
            raise InvalidInputError(
                f"--K {list(K)}: needs fx, fy of 1-1e5 px and the principal point inside the "
                f"{width}x{height} depth image"
            )
        intrinsics = Intrinsics(width, height, fx, fy, cx, cy)
    T_world_camera = load_pose(camera_pose)
    workspace = tuple(workspace_box) if workspace_box else _default_workspace(T_world_camera)
    _check_output_dir(out)
    colour = None
    if color_path is not None:
        if not color_path.is_file():
            raise InvalidInputError(f"--color {color_path}: no such file")
        colour = cv2.imread(str(color_path), cv2.IMREAD_COLOR)
        if colour is None:
            raise InvalidInputError(f"{color_path}: not a readable image")
        if colour.shape[:2] != (height, width):
            raise InvalidInputError(
                f"{color_path}: {colour.shape[1]}x{colour.shape[0]}, "
                f"but the depth is {width}x{height}"
            )
    config = PerceptionConfig(workspace=workspace, min_height=min_height)
    rgb = cv2.cvtColor(colour, cv2.COLOR_BGR2RGB) if colour is not None else None
    table = perceive_objects(depth, intrinsics, T_world_camera, config, colour=rgb)
    points = [(float(x), float(y)) for x, y in pick] if pick else []
    result = table.choose(points[0] if points else None, largest, join=points[1:])
    if previous is not None:
        tracker = RotationTracker()
        previous_mask, previous_theta = _load_previous(previous)
        tracker.update(previous_mask, previous_theta)
        result.pose[2] = tracker.update(result.mask_topdown, float(result.pose[2]))
        result.stats["registration_overlap"] = tracker.last_overlap
    outline = object_outline(result.mask_topdown, result.metres_per_pixel, result.centre,
                             result.pose)  # fmt: skip
    summary = result.summary() | {
        "workspace_m": list(workspace),
        # the object's twin: `pushbot sim push --polygon object.json` and the like take it
        "outline": {"name": twin_name(out), "frame": "object", "vertices": outline.tolist()},
        "object_number": result.index + 1,
        "objects_found": len(table.objects),
        "used_colour": table.used_colour,
    }
    listing = objects_listing(table)
    outputs = {
        "mask_topdown.png": lambda p: cv2.imwrite(p, result.mask_topdown * 255),
        "mask_image.png": lambda p: cv2.imwrite(p, result.mask_image),
        "object.json": lambda p: Path(p).write_text(strict_json(summary)),
        "objects.json": lambda p: Path(p).write_text(strict_json(listing)),
        "objects_topdown.png": lambda p: cv2.imwrite(p, _labels(table, "mask_topdown")),
        "objects_image.png": lambda p: cv2.imwrite(p, _labels(table, "mask_image")),
    }
    if colour is not None:
        outputs["overlay.png"] = lambda p: cv2.imwrite(p, _overlay(colour, table, result))
    _write_all(out, outputs)
    return summary, result.area_m2


def objects_listing(table: Any) -> dict[str, Any]:
    """Every object of a frame: its number (its pixel value in the label images), pose, size,
    height and outline in the table frame."""
    from calibration.outline import mask_contour

    objects = []
    for number, found in enumerate(table.objects, start=1):
        x, y, theta = (float(v) for v in found.pose)
        outline = mask_contour(found.mask_topdown, found.metres_per_pixel, found.centre)
        objects.append({
            "number": number,
            "pose": {"x_m": x, "y_m": y, "theta_deg": math.degrees(theta)},
            "area_m2": found.area_m2,
            "extent_m": {"length": found.extent_m[0], "width": found.extent_m[1]},
            "height_m": found.height_m,
            "outline_table_m": outline.tolist(),
        })  # fmt: skip
    return {"frame": "table", "used_colour": table.used_colour, "objects": objects}


def _labels(table: Any, attribute: str) -> np.ndarray:
    """One uint8 image of every object's mask, each painted with its number (1, 2, ...)."""
    first = getattr(table.objects[0], attribute)
    out = np.zeros(first.shape, np.uint8)
    for number, found in enumerate(table.objects, start=1):
        out[getattr(found, attribute) > 0] = min(number, 255)
    return out


def twin_name(out: Path) -> str:
    """The perceived object's name for its twin: its output folder's."""
    name = Path(out).resolve().name
    return name if name else "perceived"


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


def _overlay(colour: np.ndarray, table: Any, chosen: Any) -> np.ndarray:
    """The colour image (BGR) with every object's outline and number: the chosen one in
    magenta, the others in cyan."""
    import cv2

    out = colour.copy()
    for number, found in enumerate(table.objects, start=1):
        mask = (found.mask_image > 0).astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        ink = (255, 0, 255) if found is chosen else (255, 255, 0)
        cv2.drawContours(out, contours, -1, ink, 2)
        rows, cols = np.nonzero(mask)
        cv2.putText(out, str(number), (int(cols.mean()) - 6, int(rows.mean()) + 6),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.7, ink, 2, cv2.LINE_AA)  # fmt: skip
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
            os.chmod(tmp, 0o666 & ~current_umask())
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


