"""The camera's latest colour image in the UI, with the object's mask and the next push over it.

`camera_overlay` draws (pure, no viser): the chosen object's mask outline (magenta, as
`pushbot perceive`'s overlay.png), the next push as an arrow (red, as in the 3D scene) and the
target (a red ring with a cross; for a pose, a tick toward its heading) where it is in view.
Pushes and targets are table-frame (x, y) (a target may be (x, y, θ)) on the table surface,
projected through T_world_table, the camera's pose (base = world) and the pinhole intrinsics
(lens distortion is ignored).
`CameraView` shows it in the panel and on a frustum at the camera's pose in the 3D scene.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import viser
import viser.transforms as vtf

from pushbot.sessions.observers import Look

#: The shown image is downscaled to at most this width (px), and sent as JPEG.
MAX_WIDTH = 640
JPEG_QUALITY = 80
OUTLINE_RGB = (255, 0, 255)
OTHERS_RGB = (0, 200, 255)  # the objects not pushed
PUSH_RGB = (255, 0, 0)
TARGET_RGB = (230, 30, 30)
HALO_RGB = (0, 0, 0)  # under the arrow and the target, so they read on any background
HEADING_TICK_M = 0.04  # a pose target's tick: this long on the table, toward its heading
FRUSTUM_DEPTH_M = 0.06  # the scene's frustum: its image this far in front of the camera
PLACEHOLDER_SIZE = (640, 480)  # width, height (the sim camera's; replaced at the first look)

XY = Sequence[float] | np.ndarray


def project(
    K: np.ndarray, T_base_camera: np.ndarray, T_world_table: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2: u right, v down) of table-frame points (N, 2) on the table surface, and
    whether each lies in front of the camera. `K` = (fx, fy, cx, cy); the base is the world."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    table = np.c_[xy, np.zeros(len(xy)), np.ones(len(xy))]
    camera = (np.linalg.inv(T_base_camera) @ T_world_table @ table.T).T[:, :3]
    fx, fy, cx, cy = (float(v) for v in np.asarray(K, dtype=float).ravel()[:4])
    z = camera[:, 2]
    front = z > 1e-6
    safe = np.where(front, z, 1.0)
    uv = np.c_[fx * camera[:, 0] / safe + cx, fy * camera[:, 1] / safe + cy]
    return uv, front


def camera_overlay(
    colour: np.ndarray,
    mask: np.ndarray | None,
    K: np.ndarray | None,
    T_base_camera: np.ndarray | None,
    T_world_table: np.ndarray | None,
    push: tuple[XY, XY] | None = None,
    target: XY | None = None,
    max_width: int | None = MAX_WIDTH,
    others: np.ndarray | None = None,
) -> np.ndarray:
    """The colour image (H, W, 3 uint8 RGB), downscaled to at most `max_width`, with the mask's
    outline, the other objects' (`others`, their masks together) in cyan, the push (start, end)
    as an arrow and the target drawn over it (RGB out). Without
    `K` or the poses only the outline is drawn; what projects behind the camera is left out."""
    import cv2

    colour = np.ascontiguousarray(np.asarray(colour, dtype=np.uint8)[..., :3])
    h, w = colour.shape[:2]
    scale = 1.0 if max_width is None or w <= max_width else max_width / w
    if scale < 1.0:
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        out = cv2.resize(colour, size, interpolation=cv2.INTER_AREA)
    else:
        out = colour.copy()
    thick = max(2, round(3 * out.shape[1] / MAX_WIDTH))
    for layer, rgb in ((others, OTHERS_RGB), (mask, OUTLINE_RGB)):
        if layer is not None and np.any(layer):
            contours, _ = cv2.findContours((np.asarray(layer) > 0).astype(np.uint8),
                                           cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)  # fmt: skip
            scaled = [np.round((c + 0.5) * scale - 0.5).astype(np.int32) for c in contours]
            cv2.drawContours(out, scaled, -1, rgb, thick, cv2.LINE_AA)
    if K is None or T_base_camera is None or T_world_table is None:
        return out
    k = np.asarray(K, dtype=float).ravel()[:4]
    K_scaled = np.r_[k[:2] * scale, (k[2:] + 0.5) * scale - 0.5]  # fx, fy, cx, cy at this size

    def pixels(points: list[XY]) -> np.ndarray | None:
        uv, front = project(K_scaled, T_base_camera, T_world_table, np.asarray(points, float))
        if not front.all():
            return None
        limit = 4 * max(out.shape)  # OpenCV clips to the image, but takes only ints
        return np.round(np.clip(uv, -limit, limit)).astype(int)

    if target is not None:
        goal = np.asarray(target, dtype=float)
        points = [goal[:2]]
        if len(goal) == 3:  # a pose: where its heading points, on the table
            points.append(goal[:2] + HEADING_TICK_M * np.array([np.cos(goal[2]), np.sin(goal[2])]))
        p = pixels(points)
        if p is not None:
            c, r = (int(p[0, 0]), int(p[0, 1])), 4 * thick
            for rgb, t in ((HALO_RGB, thick + 2), (TARGET_RGB, thick)):
                cv2.circle(out, c, r, rgb, t, cv2.LINE_AA)
                cv2.line(out, (c[0] - 2 * r, c[1]), (c[0] + 2 * r, c[1]), rgb, t, cv2.LINE_AA)
                cv2.line(out, (c[0], c[1] - 2 * r), (c[0], c[1] + 2 * r), rgb, t, cv2.LINE_AA)
                if len(p) == 2:
                    tip = (int(p[1, 0]), int(p[1, 1]))
                    cv2.line(out, c, tip, rgb, t + 1, cv2.LINE_AA)
    if push is not None:
        p = pixels([push[0], push[1]])
        if p is not None:
            a, b = (int(p[0, 0]), int(p[0, 1])), (int(p[1, 0]), int(p[1, 1]))
            for rgb, t in ((HALO_RGB, thick + 3), (PUSH_RGB, thick + 1)):
                cv2.arrowedLine(out, a, b, rgb, t, cv2.LINE_AA, tipLength=0.35)
    return out


def placeholder(text: str = "no look yet", size: tuple[int, int] = PLACEHOLDER_SIZE) -> np.ndarray:
    """A grey image (width, height) that says `text` (before the first look)."""
    import cv2

    w, h = size
    out = np.full((h, w, 3), 60, np.uint8)
    for line, font_scale, y in (
        (text, 1.4, h // 2 - 16),
        ("the camera image appears here after a look", 0.8, h // 2 + 30),
    ):
        (tw, _), _ = cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 2)
        cv2.putText(out, line, ((w - tw) // 2, y), cv2.FONT_HERSHEY_SIMPLEX, font_scale,
                    (235, 235, 235), 2, cv2.LINE_AA)  # fmt: skip
    return out


class CameraView:
    """The camera's image in the panel (and on a frustum at the camera's pose in the scene),
    redrawn from the latest look with the next push and the target; handles made once.

    Calls come from the session's worker thread (looks, plans) and from viser's (a new
    target): a lock keeps each redraw whole, and the handles send it to every tab."""

    def __init__(self, server: viser.ViserServer, order: float | None = None) -> None:
        first = placeholder()
        with server.gui.add_folder("Camera", order=order):
            self.image: viser.GuiImageHandle = server.gui.add_image(
                first, label="mask outline (magenta), next push (red), target (ring)",
                format="jpeg", jpeg_quality=JPEG_QUALITY,
            )  # fmt: skip
        self.frustum: viser.CameraFrustumHandle = server.scene.add_camera_frustum(
            "/camera", fov=np.pi / 3, aspect=4 / 3, scale=0.025, color=(40, 40, 40),
            thickness=0.001, image=first, format="jpeg", jpeg_quality=JPEG_QUALITY, visible=False,
        )  # fmt: skip
        self._lock = threading.Lock()
        self._arrays: dict[str, Any] | None = None
        self._push: tuple[np.ndarray, np.ndarray] | None = None
        self._target: np.ndarray | None = None
        self.updates = 0  # redraws since the placeholder (for tests and the curious)

    def show_look(self, look: Look) -> None:
        """A new look: its image with the mask outline (the last plan's push is stale now)."""
        a = look.arrays
        if a.get("colour") is None:
            return
        with self._lock:
            self._arrays, self._push = a, None
            self._redraw()
            self._place_frustum(a)

    def show_candidates(self, arrays: dict[str, Any]) -> None:
        """A look that found several objects and none chosen: every object in cyan, to click."""
        with self._lock:
            self._arrays, self._push = arrays, None
            self._redraw()
            self._place_frustum(arrays)

    def show_push(self, start: XY, end: XY, target: XY | None) -> None:
        """The next push (and the target it heads for) over the latest look's image."""
        with self._lock:
            self._push = (np.asarray(start, float), np.asarray(end, float))
            self._target = None if target is None else np.asarray(target, float)
            self._redraw()

    def show_target(self, target: XY | None) -> None:
        """The target, (x, y) or (x, y, θ) (None: none), over the latest look's image."""
        with self._lock:
            self._target = None if target is None else np.asarray(target, float)
            self._redraw()

    def _redraw(self) -> None:
        a = self._arrays
        if a is None:
            return
        picture = camera_overlay(a["colour"], a.get("mask_image"), a.get("K"),
                                 a.get("T_base_camera"), a.get("T_world_table"),
                                 self._push, self._target,
                                 others=a.get("others_image"))  # fmt: skip
        self.image.image = picture
        if self.frustum.visible:
            self.frustum.image = picture
        self.updates += 1

    def _place_frustum(self, a: dict[str, Any]) -> None:
        T, K = a.get("T_base_camera"), a.get("K")
        if T is None or K is None:
            return
        h, w = np.asarray(a["colour"]).shape[:2]
        fy = float(np.asarray(K).ravel()[1])
        T = np.asarray(T, dtype=float)
        self.frustum.fov = float(2 * np.arctan2(h / 2, fy))  # vertical, as viser wants
        self.frustum.aspect = w / h
        # viser sizes a frustum to a fixed volume, then by `scale`: this one is so deep
        self.frustum.scale = FRUSTUM_DEPTH_M * float(np.cbrt((h / 2 / fy) ** 2 * (w / h) / 3))
        self.frustum.wxyz = vtf.SO3.from_matrix(T[:3, :3]).wxyz  # OpenCV axes, as viser's
        self.frustum.position = T[:3, 3]
        self.frustum.image = self.image.image
        self.frustum.visible = True
