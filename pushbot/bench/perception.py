"""`pushbot bench perception`: one 640x480 frame to mask and pose, vs a plain open3d pipeline."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from calibration.files import load_pose
from calibration.perception import PerceptionConfig, perceive
from hardware.types import Intrinsics

REAL = Path(__file__).resolve().parents[1] / "tests" / "data" / "real" / "tabletop_depth"
#: The real frames' table region without the robot arms (table frame, m).
REAL_WORKSPACE = (0.24, 0.62, -0.3, 0.3)


def frames() -> tuple[str, list[np.ndarray], Intrinsics, np.ndarray, PerceptionConfig]:
    """The real Primesense frames when the repository's test data is there, else a sim frame."""
    if (REAL / "primesense.tf").exists():
        depths = [np.load(REAL / f"depth_{i}.npy")[:, :, 0] for i in range(5)]
        K = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
        T = load_pose(REAL / "primesense.tf")
        return "real Primesense 640x480, 5 frames", depths, K, T, PerceptionConfig(REAL_WORKSPACE)
    from sim_backend.config import SceneConfig, SimCameraConfig
    from sim_backend.sim_camera import SimDepthCamera
    from sim_backend.sim_scene import SimScene

    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.42, 0.0, 0.6]
    scene = SimScene(SceneConfig(shape="l_shape_18x8", pose=(0.42, 0.02, 20.0)))
    config = SimCameraConfig(mount="fixed", depth_noise_at_1m=0.001)
    with SimDepthCamera(scene, config, lambda: T) as camera:
        frame = camera.read()
    scene.close()
    workspace = PerceptionConfig((0.12, 0.72, -0.3, 0.3))
    return "simulated 640x480 (no test data found)", [frame.depth], frame.intrinsics, T, workspace


def _open3d_baseline(depth: np.ndarray, K: Intrinsics, T: np.ndarray, box: tuple) -> None:
    import open3d as o3d

    intrinsic = o3d.camera.PinholeCameraIntrinsic(K.width, K.height, K.fx, K.fy, K.cx, K.cy)
    image = o3d.geometry.Image(np.ascontiguousarray(depth, dtype=np.float32))
    cloud = o3d.geometry.PointCloud.create_from_depth_image(
        image, intrinsic, np.linalg.inv(T), depth_scale=1.0, depth_trunc=5.0
    )
    cloud.segment_plane(0.004, 3, 200)
    x0, x1, y0, y1 = box
    cloud.crop(o3d.geometry.AxisAlignedBoundingBox([x0, y0, -5.0], [x1, y1, 5.0]))


def _time(fn, repeats: int) -> float:  # noqa: ANN001
    fn()  # warm caches (ray map, open3d)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1000)


def run_bench(repeats: int = 50) -> dict:
    name, depths, K, T, config = frames()
    table = perceive(depths[0], K, T, config).T_world_table
    per = max(1, repeats // len(depths))
    ours = np.mean([_time(lambda d=d: perceive(d, K, T, config), per) for d in depths])
    known = np.mean([_time(lambda d=d: perceive(d, K, T, config, table), per) for d in depths])
    base = np.mean(
        [_time(lambda d=d: _open3d_baseline(d, K, T, config.workspace), per) for d in depths]
    )
    return {
        "frame": name,
        "resolution": [K.width, K.height],
        "ms_per_frame": float(ours),
        "ms_per_frame_plane_known": float(known),
        "open3d_baseline_ms_per_frame": float(base),
        "speedup_vs_open3d": float(base / ours),
        "target_ms": 30.0,
        "repeats": per * len(depths),
    }
