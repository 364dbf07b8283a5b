"""Calibration files: YAML with metadata, written atomically and validated when read."""

from __future__ import annotations

import datetime as dt
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from hardware.errors import ConfigError, InvalidInputError
from hardware.types import Intrinsics
from pushbot_base.files import atomic_write_text

FORMAT_VERSION = 1
#: The coefficient counts OpenCV's distortion model accepts (k1 k2 p1 p2 [k3 [k4 k5 k6 ...]]).
OPENCV_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


@dataclass(frozen=True)
class IntrinsicsCalibration:
    """A camera's intrinsics, as calibrated or read from the device."""

    intrinsics: Intrinsics
    method: str
    residuals: dict[str, Any] = field(default_factory=dict)
    created: str = ""


@dataclass(frozen=True)
class HandEyeCalibration:
    """The camera's mount: T_tool_camera (eye in hand) or T_base_camera (eye to hand)."""

    setup: Literal["eye_in_hand", "eye_to_hand"]
    transform: np.ndarray
    image_size: tuple[int, int]
    method: str
    residuals: dict[str, Any] = field(default_factory=dict)
    created: str = ""

    @property
    def frame_name(self) -> str:
        return "T_tool_camera" if self.setup == "eye_in_hand" else "T_base_camera"


def now() -> str:
    return dt.datetime.now(dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def check_output_file(path: Path) -> None:
    """Refuse an output path that cannot be written, before any work is done."""
    path = Path(path)
    if path.is_dir():
        raise InvalidInputError(f"--out {path}: is a directory; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(
            f"--out {path}: cannot create its folder ({exc.strerror})"
        ) from None
    if not os.access(path.parent, os.W_OK):
        raise InvalidInputError(f"--out {path}: its folder is not writable")


def write_yaml(path: Path, document: dict[str, Any]) -> None:
    """Write atomically and durably: a temporary file in the same directory, then a rename."""
    path = Path(path)
    check_output_file(path)
    text = yaml.safe_dump(document, sort_keys=False)
    try:
        atomic_write_text(path, text, durable=True)
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot be written ({exc.strerror})") from None


def save_intrinsics(path: Path, calibration: IntrinsicsCalibration) -> None:
    k = calibration.intrinsics
    write_yaml(
        path,
        {
            "kind": "intrinsics",
            "format_version": FORMAT_VERSION,
            "created": calibration.created or now(),
            "method": calibration.method,
            "image_size": [k.width, k.height],
            "camera_matrix": k.matrix().tolist(),
            "distortion_model": k.distortion_model,
            "distortion": [float(c) for c in k.distortion],
            "residuals": calibration.residuals,
        },
    )


def save_handeye(path: Path, calibration: HandEyeCalibration) -> None:
    write_yaml(
        path,
        {
            "kind": "handeye",
            "format_version": FORMAT_VERSION,
            "created": calibration.created or now(),
            "setup": calibration.setup,
            "method": calibration.method,
            "image_size": list(calibration.image_size),
            calibration.frame_name: np.asarray(calibration.transform).tolist(),
            "residuals": calibration.residuals,
        },
    )


def load_intrinsics(path: Path, image_size: tuple[int, int] | None = None) -> IntrinsicsCalibration:
    """Read an intrinsics file (pushbot's YAML, or an autolab `.intr` JSON as the real
    recordings carry); refuse one made for another `image_size` (width, height)."""
    doc = _read(path, "intrinsics", (_from_autolab_intr, AUTOLAB_INTR))
    size = _size(doc, path, image_size)
    K = _matrix(doc, "camera_matrix", (3, 3), path)
    pinhole = abs(K[0, 1]) < 1e-9 and abs(K[1, 0]) < 1e-9 and list(K[2]) == [0.0, 0.0, 1.0]
    if not (1 <= K[0, 0] <= 1e5 and 1 <= K[1, 1] <= 1e5) or not pinhole:
        raise ConfigError(
            f"{path}: camera_matrix is not [[fx,0,cx],[0,fy,cy],[0,0,1]] with fx, fy of 1-1e5 px"
        )
    if not (0 <= K[0, 2] < size[0] and 0 <= K[1, 2] < size[1]):
        raise ConfigError(f"{path}: the principal point ({K[0, 2]}, {K[1, 2]}) is off the image")
    distortion = doc.get("distortion", [])
    if not isinstance(distortion, list) or not all(_finite(v) for v in distortion):
        raise ConfigError(f"{path}: distortion must be a list of numbers")
    if len(distortion) not in OPENCV_DISTORTION_LENGTHS:
        raise ConfigError(
            f"{path}: {len(distortion)} distortion coefficients; OpenCV's model takes "
            f"{', '.join(map(str, OPENCV_DISTORTION_LENGTHS))}"
        )
    model = doc.get("distortion_model", "brown_conrady")
    if model not in ("none", "brown_conrady"):
        raise ConfigError(f"{path}: distortion_model {model!r}; files hold OpenCV's brown_conrady")
    intrinsics = Intrinsics.from_matrix(K, size, model, distortion)
    return IntrinsicsCalibration(
        intrinsics,
        str(doc.get("method", "")),
        doc.get("residuals") or {},
        str(doc.get("created", "")),
    )


def load_handeye(path: Path, image_size: tuple[int, int] | None = None) -> HandEyeCalibration:
    """Read a hand-eye file; refuse another resolution's or a non-rigid transform."""
    doc = _read(path, "handeye")
    setup = doc.get("setup")
    if setup not in ("eye_in_hand", "eye_to_hand"):
        raise ConfigError(f"{path}: setup must be eye_in_hand or eye_to_hand, got {setup!r}")
    name = "T_tool_camera" if setup == "eye_in_hand" else "T_base_camera"
    T = _matrix(doc, name, (4, 4), path)
    problem = rigid_problem(T)
    if problem:
        raise ConfigError(f"{path}: {name} is not a rigid transform ({problem})")
    return HandEyeCalibration(
        setup,
        T,
        _size(doc, path, image_size),
        str(doc.get("method", "")),
        doc.get("residuals") or {},
        str(doc.get("created", "")),
    )


def rigid_problem(T: np.ndarray, tolerance: float = 1e-6) -> str | None:
    """Why a 4x4 matrix is not a rigid transform, or None."""
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]):
        return "last row is not 0 0 0 1"
    error = float(np.abs(R.T @ R - np.eye(3)).max())
    if error > tolerance:
        return f"rotation is not orthonormal (error {error:.2g})"
    if np.linalg.det(R) < 0:
        return "rotation is a reflection"
    return None


AUTOLAB_INTR = "an autolab .intr JSON (_fx, _fy, _cx, _cy, _width, _height)"


def _from_autolab_intr(doc: Any, path: Path) -> dict[str, Any] | None:
    """An autolab (perception) `.intr` document as pushbot's intrinsics document, or None."""
    keys = ("_fx", "_fy", "_cx", "_cy", "_width", "_height")
    if not isinstance(doc, dict) or not all(k in doc for k in keys):
        return None
    if not all(_finite(doc[k]) for k in keys) or not _finite(doc.get("_skew", 0.0)):
        raise ConfigError(f"{path}: an autolab .intr whose {', '.join(keys)} are not all numbers")
    if doc.get("_skew", 0.0) != 0.0:
        raise ConfigError(f"{path}: skew {doc['_skew']}; pushbot's camera model has none")
    return {
        "kind": "intrinsics",
        "format_version": FORMAT_VERSION,
        "image_size": [doc["_width"], doc["_height"]],
        "camera_matrix": [[doc["_fx"], 0.0, doc["_cx"]], [0.0, doc["_fy"], doc["_cy"]],
                          [0.0, 0.0, 1.0]],  # fmt: skip
        "distortion": [],
        "distortion_model": "none",
        "method": f"autolab .intr ({doc.get('_frame', 'no frame')})",
    }


def _read(path: Path, kind: str, other: tuple[Any, str] | None = None) -> dict[str, Any]:
    """Read pushbot's YAML of `kind`; `other`: (a converter that returns its document or None,
    the format's name) for a second format it may be in."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such calibration file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(
            f"{path}: not a readable YAML calibration file ({type(exc).__name__})"
        ) from None
    converted = other[0](doc, path) if other else None
    if converted is not None:
        return converted
    if not isinstance(doc, dict) or doc.get("kind") != kind:
        found = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        also = f", or {other[1]}" if other else ""
        article = "an" if kind[0] in "aeiou" else "a"
        raise ConfigError(f"{path}: not {article} {kind} calibration file (kind: {found!r}); "
                          f"pushbot reads its own YAML (kind: {kind}){also}")  # fmt: skip
    version = doc.get("format_version")
    if version != FORMAT_VERSION:
        raise ConfigError(f"{path}: format_version {version!r}; pushbot reads {FORMAT_VERSION}")
    return doc


def _size(doc: dict[str, Any], path: Path, expected: tuple[int, int] | None) -> tuple[int, int]:
    size = doc.get("image_size")
    if (
        not isinstance(size, list)
        or len(size) != 2
        or not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v <= 16384 for v in size)
    ):
        raise ConfigError(f"{path}: image_size must be [width, height] in pixels")
    if expected is not None and tuple(size) != tuple(expected):
        raise ConfigError(
            f"{path}: calibrated for {size[0]}x{size[1]}, but the images are "
            f"{expected[0]}x{expected[1]}"
        )
    return int(size[0]), int(size[1])


def _matrix(doc: dict[str, Any], key: str, shape: tuple[int, int], path: Path) -> np.ndarray:
    value = doc.get(key)
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        matrix = np.zeros(0)
    if matrix.shape != shape or not np.all(np.isfinite(matrix)):
        raise ConfigError(f"{path}: {key} must be a {shape[0]}x{shape[1]} matrix of finite numbers")
    return matrix


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def load_pose(path: Path) -> np.ndarray:
    """A camera pose T_world_camera from YAML (key `T_world_camera`, or a hand-eye file's
    `T_base_camera`), plain text (4 rows of 4 numbers) or an autolab `.tf` file (from-frame,
    to-frame, translation, 3 rotation rows)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such pose file") from None
    except (OSError, UnicodeDecodeError):
        raise ConfigError(f"{path}: not a readable text pose file") from None
    lines = [line.split() for line in text.strip().splitlines() if line.strip()]
    T = None
    try:
        numbers = [[float(v) for v in line] for line in lines]
        if len(numbers) == 4 and all(len(row) == 4 for row in numbers):
            T = np.array(numbers)
    except ValueError:
        numbers = None
    if T is None and len(lines) == 6 and len(lines[0]) == 1 and len(lines[1]) == 1:
        try:
            rows = [[float(v) for v in line] for line in lines[2:]]
        except ValueError:
            rows = []
        if [len(r) for r in rows] == [3, 3, 3, 3]:
            T = np.eye(4)
            T[:3, 3] = rows[0]
            T[:3, :3] = rows[1:]
    if T is None:
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError:
            doc = None
        if isinstance(doc, dict):
            key = next((k for k in ("T_world_camera", "T_base_camera") if k in doc), None)
            if key is not None:
                T = _matrix(doc, key, (4, 4), path)
    if T is None:
        raise ConfigError(
            f"{path}: not a camera pose (YAML with T_world_camera, 4 rows of 4 numbers, or a .tf)"
        )
    if not np.all(np.isfinite(T)):
        raise ConfigError(f"{path}: the pose has non-finite numbers")
    problem = rigid_problem(T, tolerance=1e-4)
    if problem:
        raise ConfigError(f"{path}: the pose is not a rigid transform ({problem})")
    return T
