"""Hand-eye calibration: the camera on the arm (eye in hand) or in the cell (eye to hand).

Board views at several arm poses -> OpenCV's `calibrateHandEye` (method selectable) -> a joint
least-squares refinement of the mount and the board's pose on all corners' reprojection errors.

An xArm 5 only turns its tool about the vertical, and for rotations about one axis AX = XB leaves
the mount's height along that axis unobservable. For eye in hand the refinement then uses what is
known instead: the board lies flat on the table at `board_height` (base frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from calibration.board import Board, Detection
from hardware.errors import InvalidInputError
from hardware.interfaces import DepthSource, Pusher
from hardware.look import still_frame
from hardware.types import Intrinsics, ToolPose

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_VIEWS = 4
#: A refinement ending below this reprojection RMS (px) has converged.
GOOD_FIT_PX = 1.0
#: A result worse than this (px) is refused, not saved.
MAX_FIT_PX = 2.0
#: Relative rotations whose axes all lie within this of one another count as one axis.
ONE_AXIS_DEG = 5.0
Setup = Literal["eye_in_hand", "eye_to_hand"]


@dataclass(frozen=True)
class BoardView:
    """One arm pose with the board seen from the camera."""

    T_base_tool: np.ndarray
    detection: Detection
    T_camera_board: np.ndarray
    pnp_rms_px: float


@dataclass
class HandEyeResult:
    setup: Setup
    transform: np.ndarray  # T_tool_camera (eye in hand) or T_base_camera (eye to hand)
    board: np.ndarray  # T_base_board (eye in hand) or T_tool_board (eye to hand)
    method: str
    residuals: dict[str, float] = field(default_factory=dict)


def _matrix(rotvec: np.ndarray, t: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation  # scipy loads in 0.4 s: only when solving

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def board_pose(detection: Detection, intrinsics: Intrinsics) -> tuple[np.ndarray, float]:
    """T_camera_board by PnP (IPPE for a plane, then Levenberg-Marquardt) and its RMS in px."""
    K, dist = intrinsics.matrix(), np.array(intrinsics.distortion, dtype=float)
    obj, img = detection.object_points.astype(np.float64), detection.image_points.astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise InvalidInputError("the board's pose could not be solved from its corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, axis=1))))
    return _matrix(rvec.ravel(), tvec.ravel()), rms


def viewing_poses(home: ToolPose, count: int, seed: int = 0) -> list[ToolPose]:
    """`count` tool poses around `home` (±3 cm, -4..+2 cm in height, ±30° of yaw), home first."""
    rng = np.random.default_rng(seed)
    poses = [home]
    for _ in range(count - 1):
        dx, dy = rng.uniform(-0.03, 0.03, 2)
        dz = rng.uniform(-0.04, 0.02)
        dyaw = math.radians(rng.uniform(-30.0, 30.0))
        poses.append(ToolPose.pointing_down(home.x + dx, home.y + dy, home.z + dz, home.yaw + dyaw))
    return poses


def collect_views(
    camera: DepthSource,
    pusher: Pusher,
    poses: Sequence[ToolPose],
    board: Board,
    intrinsics: Intrinsics | None = None,
    progress: bool = False,
    settle_s: float = 0.2,
) -> tuple[list[BoardView], dict[int, str]]:
    """Move to each pose (through whatever safety layer `pusher` has), look once the arm has
    settled (`settle_s`), detect the board."""
    views, skipped = [], {}
    iterator = poses
    if progress:
        from pushbot_base.progress import progress_bar

        iterator = progress_bar(poses, desc="board views", unit="pose")
    for i, pose in enumerate(iterator):
        pusher.move_to(pose, pusher.travel_speed)
        frame = still_frame(camera, pusher, settle_s).frame
        k = intrinsics or frame.intrinsics
        gray = cv2.cvtColor(frame.colour, cv2.COLOR_RGB2GRAY)
        found = board.detect(gray)
        if isinstance(found, str):
            skipped[i] = found
            continue
        T_camera_board, rms = board_pose(found, k)
        views.append(BoardView(pusher.tool_pose().matrix(), found, T_camera_board, rms))
    return views, skipped


def rotation_axes_spread(motions: Sequence[np.ndarray]) -> float:
    """The largest angle (deg) between the rotation axes of the relative motions."""
    from scipy.spatial.transform import Rotation

    axes = []
    for T in motions:
        rotvec = Rotation.from_matrix(T[:3, :3]).as_rotvec()
        if np.linalg.norm(rotvec) > math.radians(2.0):
            axes.append(rotvec / np.linalg.norm(rotvec))
    if len(axes) < 2:
        return 0.0
    axes = np.array(axes)
    cosines = np.abs(axes @ axes.T).clip(0, 1)
    return float(np.degrees(np.arccos(cosines.min())))


def solve_handeye(
    views: Sequence[BoardView],
    intrinsics: Intrinsics,
    setup: Setup = "eye_in_hand",
    method: str = "park",
    board_height: float | None = None,
) -> HandEyeResult:
    """The camera mount from board views; see the module's note on `board_height`."""
    if method not in METHODS:
        raise InvalidInputError(f"unknown hand-eye method {method!r}; one of {', '.join(METHODS)}")
    if len(views) < MIN_VIEWS:
        raise InvalidInputError(f"{len(views)} usable board views; hand-eye needs {MIN_VIEWS}")
    tool = [
        v.T_base_tool if setup == "eye_in_hand" else np.linalg.inv(v.T_base_tool) for v in views
    ]
    X0 = _opencv(tool, views, method)
    motions = [np.linalg.inv(tool[0]) @ T for T in tool[1:]]
    one_axis = rotation_axes_spread(motions) < ONE_AXIS_DEG
    flat_board = setup == "eye_in_hand" and board_height is not None
    if one_axis and not flat_board:
        raise InvalidInputError(
            "the arm turned about one axis only (as an xArm 5 does), which leaves the mount's "
            "height unobservable; give the board's height on the table (eye in hand)"
        )
    # Each of OpenCV's methods starts a refinement (the chosen one first); for one-axis motion
    # some start far off (their rotation about that axis is unobservable to them), so keep
    # the best fit.
    fits = []
    for name in [method, *(m for m in METHODS if m != method)]:
        start = X0 if name == method else _opencv(tool, views, name)
        if not np.all(np.isfinite(start)):  # a degenerate start (NaN) from that method
            continue
        fits.append(
            (*_refine(views, intrinsics, setup, start, board_height if flat_board else None), name)
        )
        if fits[-1][2] < GOOD_FIT_PX:
            break
    if not fits:
        raise InvalidInputError("hand-eye: no OpenCV method gave a starting point; vary the poses")
    X, Y, rms, start_method = min(fits, key=lambda f: f[2])
    if rms > MAX_FIT_PX:
        raise InvalidInputError(
            f"hand-eye did not fit: {rms:.1f} px reprojection error (> {MAX_FIT_PX} px); check "
            "the board spec, that the board stayed put, and the intrinsics"
        )
    residuals = _consistency(views, setup, X, Y)
    residuals.update(
        reprojection_rms_px=rms,
        views=len(views),
        rotation_axes_spread_deg=rotation_axes_spread(motions),
    )
    if np.all(np.isfinite(X0)):  # how far the chosen method's own answer was
        residuals["opencv_vs_refined_mm"] = float(np.linalg.norm(X0[:3, 3] - X[:3, 3]) * 1000)
        residuals["opencv_vs_refined_deg"] = angle_deg(X0[:3, :3], X[:3, :3])
    label = f"opencv calibrateHandEye ({method}) + reprojection refinement"
    if start_method != method:
        label += f" (started from {start_method}: {method}'s start did not converge)"
    if flat_board:
        label += f", board flat at z = {board_height} m"
    return HandEyeResult(setup, X, Y, label, residuals)


def _opencv(tool: Sequence[np.ndarray], views: Sequence[BoardView], method: str) -> np.ndarray:
    R_x, t_x = cv2.calibrateHandEye(
        [T[:3, :3] for T in tool],
        [T[:3, 3] for T in tool],
        [v.T_camera_board[:3, :3] for v in views],
        [v.T_camera_board[:3, 3] for v in views],
        method=METHODS[method],
    )
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R_x, t_x.ravel()
    return X


def _corners_in_camera(
    setup: Setup, X: np.ndarray, Y: np.ndarray, T_base_tool: np.ndarray
) -> np.ndarray:
    """T_camera_board for one view, from the mount X and the board pose Y."""
    if setup == "eye_in_hand":  # Y = T_base_board
        return np.linalg.inv(T_base_tool @ X) @ Y
    return np.linalg.inv(X) @ T_base_tool @ Y  # X = T_base_camera, Y = T_tool_board


def _refine(
    views: Sequence[BoardView],
    intrinsics: Intrinsics,
    setup: Setup,
    X0: np.ndarray,
    board_height: float | None,
) -> tuple[np.ndarray, np.ndarray, float]:
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    K, dist = intrinsics.matrix(), np.array(intrinsics.distortion, dtype=float)
    Y0 = np.mean(
        [
            (v.T_base_tool @ X0 @ v.T_camera_board)
            if setup == "eye_in_hand"
            else (np.linalg.inv(v.T_base_tool) @ X0 @ v.T_camera_board)
            for v in views
        ],
        axis=0,
    )
    Y0[:3, :3] = Rotation.from_matrix(Y0[:3, :3]).as_matrix()  # the nearest rotation
    # A board lying flat: its z is down (OpenCV's usual corner order) or up (the mirrored order);
    # the side comes from the first estimate.
    flip = np.diag([1.0, -1.0, -1.0]) if Y0[2, 2] < 0 else np.eye(3)

    def unpack(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = _matrix(params[:3], params[3:6])
        if board_height is None:
            return X, _matrix(params[6:9], params[9:12])
        x, y, yaw = params[6:9]
        Y = np.eye(4)
        Y[:3, :3] = Rotation.from_euler("z", yaw).as_matrix() @ flip
        Y[:3, 3] = [x, y, board_height]
        return X, Y

    x0 = [*Rotation.from_matrix(X0[:3, :3]).as_rotvec(), *X0[:3, 3]]
    if board_height is None:
        x0 += [*Rotation.from_matrix(Y0[:3, :3]).as_rotvec(), *Y0[:3, 3]]
    else:
        board_x = Y0[:3, 0]
        x0 += [Y0[0, 3], Y0[1, 3], math.atan2(board_x[1], board_x[0])]

    def residual(params: np.ndarray) -> np.ndarray:
        X, Y = unpack(params)
        errors = []
        for v in views:
            T = _corners_in_camera(setup, X, Y, v.T_base_tool)
            rvec, _ = cv2.Rodrigues(T[:3, :3])
            projected, _ = cv2.projectPoints(
                v.detection.object_points.astype(np.float64), rvec, T[:3, 3], K, dist
            )
            errors.append((projected.reshape(-1, 2) - v.detection.image_points).ravel())
        return np.concatenate(errors)

    fit = least_squares(residual, np.array(x0, dtype=float), method="lm", x_scale="jac")
    X, Y = unpack(fit.x)
    rms = float(np.sqrt(np.mean(fit.fun.reshape(-1, 2) ** 2 * 2)))
    return X, Y, rms


def angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle between two rotations, degrees."""
    cos = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _consistency(
    views: Sequence[BoardView], setup: Setup, X: np.ndarray, Y: np.ndarray
) -> dict[str, float]:
    """How far each view's board pose (through the arm and the mount) is from the fitted one."""
    translation, rotation = [], []
    for v in views:
        base = v.T_base_tool if setup == "eye_in_hand" else np.linalg.inv(v.T_base_tool)
        seen = base @ X @ v.T_camera_board
        translation.append(np.linalg.norm(seen[:3, 3] - Y[:3, 3]) * 1000)
        rotation.append(angle_deg(seen[:3, :3], Y[:3, :3]))
    return {
        "board_translation_mean_mm": float(np.mean(translation)),
        "board_translation_max_mm": float(np.max(translation)),
        "board_rotation_mean_deg": float(np.mean(rotation)),
        "board_rotation_max_deg": float(np.max(rotation)),
    }
