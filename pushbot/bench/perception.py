"""`pushbot bench perception`: one 640x480 RGB-D frame to every object's masks and pose, vs a
plain open3d pipeline."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.perception import PerceptionConfig, perceive_objects
from hardware.types import Intrinsics

DATA = Path(__file__).resolve().parents[2] / "tests" / "data" / "real"
SETS = ("tabletop_depth", "clutter_primesense")


@dataclass
class BenchFrames:
    name: str
    depths: list[np.ndarray]
    colours: list[np.ndarray | None]
    K: Intrinsics
    T: np.ndarray
    config: PerceptionConfig


def frames() -> BenchFrames:
    """The 10 real Primesense RGB-D frames when the repository's test data is there, else one
    simulated frame."""
    if all((DATA / name / "primesense.tf").exists() for name in SETS):
        from pushbot.eval.perception import TABLETOP_K, TABLETOP_WORKSPACE, load_frames

        real = [f for name in SETS for f in load_frames(DATA / name)]
        return BenchFrames(
            f"real Primesense 640x480 RGB-D, {len(real)} frames ({', '.join(SETS)})",
            [f.depth[:, :, 0] for f in real], [f.colour for f in real], TABLETOP_K,
            real[0].T_world_camera, PerceptionConfig(TABLETOP_WORKSPACE),
        )  # fmt: skip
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
    return BenchFrames("simulated 640x480 RGB-D (no test data found)", [frame.depth],
                       [frame.colour], frame.intrinsics, T, workspace)  # fmt: skip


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
    """ms per frame (the mean over the frames of each one's median): every object found, with
    colour and depth, with the table plane fitted and given, and depth only; a plain open3d
    pipeline on the same frames."""
    bench = frames()
    K, T, config = bench.K, bench.T, bench.config
    pairs = list(zip(bench.depths, bench.colours, strict=True))
    table = perceive_objects(pairs[0][0], K, T, config).T_world_table
    per = max(1, repeats // len(pairs))

    def mean_ms(fn) -> float:  # noqa: ANN001
        return float(np.mean([_time(lambda d=d, c=c: fn(d, c), per) for d, c in pairs]))

    ours = mean_ms(lambda d, c: perceive_objects(d, K, T, config, colour=c))
    known = mean_ms(lambda d, c: perceive_objects(d, K, T, config, table, colour=c))
    depth_only = mean_ms(lambda d, c: perceive_objects(d, K, T, config))
    base = mean_ms(lambda d, c: _open3d_baseline(d, K, T, config.workspace))
    return {
        "frame": bench.name,
        "resolution": [K.width, K.height],
        "ms_per_frame": ours,
        "ms_per_frame_plane_known": known,
        "ms_per_frame_depth_only": depth_only,
        "open3d_baseline_ms_per_frame": base,
        "speedup_vs_open3d": base / ours,
        "target_ms": 30.0,
        "repeats": per * len(pairs),
    }
