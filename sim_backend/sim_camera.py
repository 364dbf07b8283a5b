"""A simulated RGB-D camera: pybullet renders colour and depth through a pinhole model.

Mounted on the simulated arm (eye in hand: its pose follows the tool) or fixed. Depth gets the
stereo error model of a RealSense (std growing with the square of the depth) and random dropout;
the faults of the config (a hang, dropped frames) are injected here.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from hardware.errors import CameraTimeoutError
from hardware.interfaces import DepthSource, PoseProvider
from hardware.registry import DeviceContext
from hardware.types import Frame, Intrinsics
from sim_backend.bullet import p
from sim_backend.config import SimCameraConfig
from sim_backend.sim_scene import SimScene

#: OpenGL's camera looks down its -z with y up; the optical frame looks down +z with y down.
GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])


def projection_matrix(k: Intrinsics, near: float, far: float) -> np.ndarray:
    """The OpenGL projection of the pinhole `k`, pixel centres at integer coordinates.

    pybullet's TinyRenderer samples pixel (u, r) at window (u, H - 1 - r), not at the pixel's
    centre: hence no half-pixel term in x and a whole pixel in y (measured: a rendered box's
    centroid lands within 0.1 px of its projection).
    """
    w, h = k.width, k.height
    return np.array(
        [
            [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
            [0.0, 2 * k.fy / h, 2 * (k.cy + 1) / h - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def linear_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth along the optical axis from an OpenGL depth buffer in [0, 1]."""
    return (far * near / (far - (far - near) * buffer)).astype(np.float32)


class SimDepthCamera(DepthSource):
    """The RealSense stand-in; `pose_provider` gives T_base_camera (e.g. the arm's tool x mount)."""

    name = "sim camera"

    def __init__(
        self, scene: SimScene, config: SimCameraConfig, pose_provider: PoseProvider
    ) -> None:
        self.scene = scene
        self.config = config
        self.pose_provider = pose_provider
        self.intrinsics = Intrinsics(
            width=config.width,
            height=config.height,
            fx=config.fx,
            fy=config.fy,
            cx=(config.width - 1) / 2 if config.cx is None else config.cx,
            cy=(config.height - 1) / 2 if config.cy is None else config.cy,
        )
        self._projection = projection_matrix(self.intrinsics, config.near, config.far)
        self._connected = False
        self._frame_number = 0
        self._delivered = 0
        self._last_stamp = -math.inf
        #: Frames captured by the stream, not read yet: (stamp, number, camera pose, scene).
        self._queue: deque[tuple[float, int, np.ndarray, list]] = deque(maxlen=config.frame_queue)
        self._next_capture = math.inf

    @classmethod
    def from_context(cls, config: SimCameraConfig, context: DeviceContext) -> SimDepthCamera:
        """The registry's factory: the camera in the rig's scene, posed by its pose provider."""
        return cls(context.world, config, context.pose_provider)

    def _open(self) -> None:
        self._connected = True
        self._delivered = 0
        self._queue.clear()
        if self.config.frame_queue:
            self._next_capture = self.scene.time + 1.0 / self.config.fps
            self.scene.step_listeners.append(self._capture)

    def _close(self) -> None:
        self._connected = False
        if self._capture in self.scene.step_listeners:
            self.scene.step_listeners.remove(self._capture)

    @property
    def _is_open(self) -> bool:
        return self._connected

    def _capture(self) -> None:
        """Called after each simulation step: a frame is captured at every frame period (the
        scene's state kept, to be rendered when it is read)."""
        now = self.scene.time
        if now + 1e-9 < self._next_capture:
            return
        self._next_capture = now + 1.0 / self.config.fps
        pose = self.pose_provider()
        if pose is not None:
            self._last_stamp = now
            self._queue.append((now, self._next_number(), pose.copy(), self.scene.snapshot()))

    def _next_number(self) -> int:
        self._frame_number += 1
        drop = self.config.faults.drop_every
        if drop and self._frame_number % drop == 0:
            self._frame_number += 1  # the dropped frame's number is skipped, as on a real stream
        return self._frame_number

    def read(self, timeout: float = 1.0) -> Frame:
        """The oldest frame the stream holds (captured while the scene moved), else one now."""
        self.require_connected()
        faults = self.config.faults
        if (
            faults.timeout_after_frames is not None
            and self._delivered >= faults.timeout_after_frames
        ):
            time.sleep(timeout)
            raise CameraTimeoutError(f"{self.name}: no frame within {timeout} s (injected hang)")
        self._delivered += 1
        with self.scene.lock:  # the world steps (and captures) under it, from the arm's thread
            if not self._queue:
                return self.render(self._next_number())
            stamp, number, pose, captured = self._queue.popleft()
            now = self.scene.snapshot()
            self.scene.restore(captured)
            try:
                return self._render(number, pose, stamp)
            finally:
                self.scene.restore(now)

    def read_latest(self, timeout: float = 1.0) -> Frame:
        """The newest frame the stream holds (older ones are dropped), else one now."""
        with self.scene.lock:
            while len(self._queue) > 1:
                self._queue.popleft()
        return self.read(timeout)

    def render(self, frame_number: int = 0) -> Frame:
        """Render the scene now from the camera's current pose."""
        T_base_camera = self.pose_provider()
        if T_base_camera is None:
            raise CameraTimeoutError(f"{self.name}: its mount reports no pose")
        with self.scene.lock:
            # the sim clock, but advancing at the frame rate while nothing moves
            stamp = max(self.scene.time, self._last_stamp + 1.0 / self.config.fps)
            self._last_stamp = stamp
            return self._render(frame_number, T_base_camera, stamp)

    def _render(self, frame_number: int, T_base_camera: np.ndarray, stamp: float) -> Frame:
        """The scene as it is, from `T_base_camera`, stamped `stamp` (the capture time)."""
        k, cfg = self.intrinsics, self.config
        view = np.linalg.inv(self.scene.world_from_base(T_base_camera) @ GL_FROM_OPTICAL)
        with self.scene.lock:
            _, _, rgba, depth_buffer, _ = p.getCameraImage(
                k.width,
                k.height,
                viewMatrix=view.T.flatten().tolist(),
                projectionMatrix=self._projection.T.flatten().tolist(),
                renderer=p.ER_TINY_RENDERER,
                flags=p.ER_NO_SEGMENTATION_MASK,
                physicsClientId=self.scene.client,
            )
        colour = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3].copy()
        buffer = np.asarray(depth_buffer, dtype=np.float64).reshape(k.height, k.width)
        depth = linear_depth(buffer, cfg.near, cfg.far)
        depth[buffer >= 1.0 - 1e-7] = 0.0  # nothing within the far plane: no return
        rng = np.random.default_rng([cfg.seed, frame_number])
        if cfg.depth_noise_at_1m > 0:
            noise = rng.standard_normal(depth.shape).astype(np.float32)
            depth = np.where(depth > 0, depth + cfg.depth_noise_at_1m * depth**2 * noise, 0.0)
        if cfg.dropout > 0:
            depth[rng.random(depth.shape) < cfg.dropout] = 0.0
        return Frame(
            colour=colour,
            depth=depth.astype(np.float32),
            intrinsics=k,
            timestamp=stamp,
            frame_number=frame_number,
            T_base_camera=T_base_camera.copy(),
            capture_time=stamp,
        )
