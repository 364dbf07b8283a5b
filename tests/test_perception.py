"""Perception: real overhead frames against their masks, simulated frames against the truth,
bad frames refused, rotation tracked."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from shapely.geometry import Polygon

from calibration.perception import PerceptionConfig, perceive
from calibration.pose import mask_pose
from calibration.tracking import RotationTracker
from hardware.errors import InvalidInputError
from hardware.types import Intrinsics
from pushbot.cli import main
from pushbot.eval.perception import TABLETOP_WORKSPACE, frame_iou, load_frames
from sim_backend.config import SceneConfig, SimCameraConfig
from sim_backend.geometry import rasterize_polygon
from sim_backend.shapes import get_shape
from sim_backend.sim_camera import SimDepthCamera
from sim_backend.sim_scene import SimScene

REAL = Path(__file__).resolve().parent / "data" / "real" / "tabletop_depth"
K = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


def test_real_frames_image_masks_against_the_source_masks():
    """Tuned on tabletop_depth; clutter_primesense, never tuned on, must meet the issue's
    targets with colour; depth-only frames still work."""
    config = PerceptionConfig(TABLETOP_WORKSPACE)
    held_out = [frame_iou(f, config) for f in load_frames(REAL.parent / "clutter_primesense")]
    ious = [f["iou"] for f in held_out]
    assert len(ious) == 5
    assert min(ious) >= 0.75 and np.mean(ious) >= 0.88
    assert all(f["objects"] >= 2 for f in held_out)  # two to six objects in each
    tuned = [frame_iou(f, config, use_colour=False) for f in load_frames(REAL)]
    assert all(f["objects"] == 1 for f in tuned)
    assert min(f["iou"] for f in tuned) >= 0.7 and np.mean([f["iou"] for f in tuned]) >= 0.85


def test_several_objects_are_listed_and_one_is_chosen(tmp_path, capsys):
    """The five objects of a real clutter frame: refused in one line naming them, unless one
    is picked; every object's mask, pose and outline written."""
    clutter = REAL.parent / "clutter_primesense"
    args = ["perceive", "--depth", str(clutter / "depth_0.npy"), "--color",
            str(clutter / "color_0.png"), "--K", "525", "525", "319.5", "239.5",
            "--camera-pose", str(clutter / "primesense.tf"), "--workspace", "0.24", "0.62",
            "-0.3", "0.3"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "none")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "5 objects on the table: #1 at (" in error
    assert error.endswith("; choose one (--pick X,Y in the table frame, or --largest)")
    assert not any((tmp_path / "none").glob("*"))
    assert main([*args, "--out", str(tmp_path / "far"), "--pick", "0.1,0.1"]) == 2
    assert "no object at (0.100, 0.100) m" in capsys.readouterr().err
    listing_pick = (0.485, 0.042)  # the flashlight, #2 by size
    assert main([*args, "--out", str(tmp_path / "pick"), "--pick", "0.485,0.042", "--json"]) == 0
    chosen = json.loads(capsys.readouterr().out)
    assert chosen["object_number"] == 2 and chosen["objects_found"] == 5
    assert chosen["pose"]["x_m"] == pytest.approx(listing_pick[0], abs=0.01)
    listing = json.loads((tmp_path / "pick" / "objects.json").read_text())
    assert [o["number"] for o in listing["objects"]] == [1, 2, 3, 4, 5]
    areas = [o["area_m2"] for o in listing["objects"]]
    assert areas == sorted(areas, reverse=True)
    labels = cv2.imread(str(tmp_path / "pick" / "objects_image.png"), cv2.IMREAD_GRAYSCALE)
    chosen_mask = cv2.imread(str(tmp_path / "pick" / "mask_image.png"), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(labels)) == {0, 1, 2, 3, 4, 5}
    assert np.array_equal(labels == 2, chosen_mask > 0)
    reference = cv2.imread(str(clutter / "segmask_0.png"), cv2.IMREAD_GRAYSCALE) > 0
    union = labels > 0
    assert (union & reference).sum() / (union | reference).sum() > 0.85
    for entry in listing["objects"]:  # each outline is its mask's
        polygon = Polygon(entry["outline_table_m"])
        assert polygon.is_valid and polygon.area == pytest.approx(entry["area_m2"], rel=0.25)
    assert main([*args, "--out", str(tmp_path / "big"), "--largest", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object_number"] == 1


def rotation_matrix(theta: float) -> np.ndarray:
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


@pytest.fixture(scope="module")
def sim_frame():
    """An L-shape on the simulated table seen by a camera 0.6 m up, tilted 12°."""
    pose = (0.42, 0.03, 25.0)
    scene = SimScene(SceneConfig(shape="l_shape_18x8", pose=pose))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [180, 12, 0], degrees=True).as_matrix()
    axis = T[:3, 2]
    T[:3, 3] = np.array([0.40, 0.0, 0.0]) - axis * (0.6 / -axis[2])  # looking at (0.40, 0)
    config = SimCameraConfig(mount="fixed", depth_noise_at_1m=0.001, dropout=0.005)
    with SimDepthCamera(scene, config, lambda: T) as camera:
        frame = camera.read()
    scene.close()
    return frame, pose


def footprint(pose: tuple[float, float, float], shift: np.ndarray, config: PerceptionConfig):
    x, y, yaw = pose
    vertices = get_shape("l_shape_18x8").vertices @ rotation_matrix(math.radians(yaw)).T
    return rasterize_polygon(vertices + [x, y] + shift, 0.003, 224, config.centre)


@pytest.mark.parametrize("world_offset", [(0.0, 0.0, 0.0), (0.1, -0.05, 0.16)])
def test_simulated_frame_topdown_mask_and_pose(sim_frame, world_offset):
    frame, pose = sim_frame
    T_world_base = np.eye(4)
    T_world_base[:3, 3] = world_offset  # the table is not at z = 0 in the world
    shift = np.array(world_offset[:2])
    config = PerceptionConfig((0.12 + shift[0], 0.72 + shift[0], -0.3 + shift[1], 0.3 + shift[1]))
    result = perceive(frame.depth, frame.intrinsics, T_world_base @ frame.T_base_camera, config)
    assert result.T_world_table[2, 3] == pytest.approx(world_offset[2], abs=0.001)
    truth = footprint(pose, shift, config)
    iou = (result.mask_topdown & truth).sum() / (result.mask_topdown | truth).sum()
    assert iou > 0.9
    assert 0.95 < result.mask_topdown.sum() / truth.sum() < 1.08  # no systematic growth
    true_pose, _ = mask_pose(truth, 0.003, config.centre)
    assert np.linalg.norm(result.pose[:2] - true_pose[:2]) < 0.003
    assert abs(math.remainder(result.pose[2] - true_pose[2], math.pi)) < math.radians(2)
    assert result.mask_image.shape == frame.depth.shape
    assert result.mask_image.dtype == np.uint8 and set(np.unique(result.mask_image)) == {0, 255}


def test_a_tilted_table_is_found(sim_frame):
    frame, _ = sim_frame
    tilt = np.eye(4)
    tilt[:3, :3] = Rotation.from_euler("y", 3, degrees=True).as_matrix()
    result = perceive(frame.depth, frame.intrinsics, tilt @ frame.T_base_camera,
                      PerceptionConfig((0.12, 0.72, -0.3, 0.3)))  # fmt: skip
    normal = result.T_world_table[:3, 2]
    assert math.degrees(math.acos(normal @ tilt[:3, 2])) < 0.2


def flat_scene(patches: list[tuple[int, int, int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """A camera 0.5 m straight above a table at world z = 0, with 2 cm boxes at pixel boxes."""
    depth = np.full((480, 640), 0.5, np.float32)
    for r0, r1, c0, c1 in patches:
        depth[r0:r1, c0:c1] = 0.48
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, 0.5]
    return depth, T


def test_none_several_and_edge_objects_are_refused():
    config = PerceptionConfig((-0.25, 0.25, -0.2, 0.2))
    depth, T = flat_scene([])
    with pytest.raises(InvalidInputError, match="no object on the table"):
        perceive(depth, K, T, config)
    depth, T = flat_scene([(200, 240, 150, 200), (200, 240, 400, 450)])
    with pytest.raises(InvalidInputError, match="2 objects on the table"):
        perceive(depth, K, T, config)
    # a small piece 1.0 cm from a larger part is the same object (a handle depth broke off) ...
    depth, T = flat_scene([(200, 240, 300, 340), (210, 230, 352, 370)])
    assert perceive(depth, K, T, config).area_m2 > 15e-4
    # ... two objects of their own size 1.0 cm apart are two
    depth, T = flat_scene([(200, 240, 300, 340), (200, 240, 352, 380)])
    with pytest.raises(InvalidInputError, match="2 objects on the table: #1 at"):
        perceive(depth, K, T, config)
    depth, T = flat_scene([(200, 240, 0, 60)])  # at x = -0.3 m: beyond the workspace's edge
    with pytest.raises(InvalidInputError, match="touches the workspace edge"):
        perceive(depth, K, T, config)


def test_bad_poses_heights_and_units_are_refused():
    depth, T = flat_scene([(200, 240, 300, 340)])
    config = PerceptionConfig((-0.25, 0.25, -0.2, 0.2))
    with pytest.raises(InvalidInputError, match="camera is below the table plane"):
        flipped = T.copy()
        flipped[:3, 3] = [0.0, 0.0, -0.5]
        flipped[:3, :3] = np.diag([1.0, 1.0, 1.0])
        perceive(depth, K, flipped, config)
    with pytest.raises(InvalidInputError, match="tilted 90°"):
        sideways = T.copy()
        sideways[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()
        sideways[:3, 3] = [-0.5, 0.0, 0.0]
        perceive(depth, K, sideways, PerceptionConfig((-0.3, 0.3, -0.3, 0.3)))
    with pytest.raises(InvalidInputError, match="look like millimetres"):
        perceive(depth * 1000, K, T, config)
    for low, high in ((0.0, 0.3), (-1.0, 0.3), (0.05, 0.01), (float("nan"), 0.3)):
        with pytest.raises(InvalidInputError, match="min_height"):
            PerceptionConfig(min_height=low, max_height=high)


def test_an_object_cut_off_by_the_image_edge_is_refused():
    depth, T = flat_scene([(200, 240, 600, 640)])  # runs off the image's right edge
    with pytest.raises(InvalidInputError, match="cut off by the edge of the camera's view"):
        perceive(depth, K, T, PerceptionConfig((-0.33, 0.33, -0.25, 0.25)))


def test_a_write_failure_leaves_the_old_outputs_and_no_new_ones(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["perceive", "--depth", str(REAL / "depth_2.npy"), "--K", "525", "525", "319.5",
            "239.5", "--camera-pose", str(REAL / "primesense.tf"), "--workspace", "0.24", "0.62",
            "-0.3", "0.3", "--out", str(out)]  # fmt: skip
    assert main([*args, "--color", str(REAL / "color_2.png")]) == 0
    assert (out / "overlay.png").exists()
    assert main(args) == 0  # without --color: the stale overlay goes
    assert not (out / "overlay.png").exists()
    (out / "mask_image.png").unlink()
    (out / "mask_image.png").mkdir()  # an output that cannot be written
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    assert main(args) == 2
    assert "mask_image.png: is a directory" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before  # nothing replaced
    assert main([*args[:-1], str(out / "object.json")]) == 2  # --out is a file
    assert "exists and is not a directory" in capsys.readouterr().err


def test_bad_frames_via_the_cli_leave_nothing_behind(tmp_path, capsys):
    pose = tmp_path / "pose.txt"
    pose.write_text("1 0 0 0\n0 -1 0 0\n0 0 -1 0.5\n0 0 0 1\n")
    cases = {
        "nan.npy": (np.full((480, 640), np.nan, np.float32), "the depth frame is empty"),
        "zeros.npy": (np.zeros((480, 640), np.float32), "the depth frame is empty"),
        "shape.npy": (np.ones((480, 640, 3), np.float32), "depth must be (H, W)"),
        "ints.npy": (np.ones((480, 640), np.uint16), "depth must be float metres"),
    }
    for name, (array, message) in cases.items():
        np.save(tmp_path / name, array)
        out = tmp_path / f"out-{name}"
        code = main(["perceive", "--depth", str(tmp_path / name), "--K", "525", "525", "319.5",
                     "239.5", "--camera-pose", str(pose), "--out", str(out)])  # fmt: skip
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and "\n" not in err, (name, err)
        assert not out.exists() or not any(out.iterdir())
    (tmp_path / "text.npy").write_text("not numpy")
    code = main(["perceive", "--depth", str(tmp_path / "text.npy"), "--K", "525", "525", "319.5",
                 "239.5", "--camera-pose", str(pose), "--out", str(tmp_path / "o")])  # fmt: skip
    assert code == 2
    assert "not a .npy depth array" in capsys.readouterr().err


def test_perceive_cli_on_a_real_frame(tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    args = ["--K", "525", "525", "319.5", "239.5", "--camera-pose", str(REAL / "primesense.tf"),
            "--workspace", "0.24", "0.62", "-0.3", "0.3"]  # fmt: skip
    assert main(["perceive", "--depth", str(REAL / "depth_2.npy"), "--color",
                 str(REAL / "color_2.png"), *args, "--out", str(first)]) == 0  # fmt: skip
    capsys.readouterr()
    topdown = cv2.imread(str(first / "mask_topdown.png"), cv2.IMREAD_GRAYSCALE)
    image = cv2.imread(str(first / "mask_image.png"), cv2.IMREAD_GRAYSCALE)
    assert topdown.shape == (224, 224) and image.shape == (480, 640)
    assert (first / "overlay.png").exists()
    report = json.loads((first / "object.json").read_text())
    assert report["table_height_m"] == pytest.approx(0.160, abs=0.003)  # SOURCE.md's measure
    assert 0.004 < report["area_m2"] < 0.02
    # the same frame again, continuing from the first: θ carries over unchanged
    assert main(["perceive", "--depth", str(REAL / "depth_2.npy"), *args, "--previous",
                 str(first), "--out", str(second), "--json"]) == 0  # fmt: skip
    again = json.loads(capsys.readouterr().out)
    assert again["pose"]["theta_deg"] == pytest.approx(report["pose"]["theta_deg"], abs=0.3)
    assert again["registration_overlap"] > 0.95


@pytest.mark.parametrize("name", ["triangle_eq_8", "square_9"])
def test_rotation_tracking_of_3_and_4_fold_shapes_through_perception(name):
    """Rendered, noisy frames of a shape turned 20° per push (its symmetries repeat every
    120° or 90°, so the masks alone are ambiguous)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.42, 0.0, 0.5]
    config = PerceptionConfig((0.12, 0.72, -0.3, 0.3))
    tracker = RotationTracker()
    for k in range(8):
        yaw = 5.0 + 20.0 * k
        scene = SimScene(SceneConfig(shape=name, pose=(0.40 + 0.005 * k, 0.01, yaw)))
        camera_config = SimCameraConfig(mount="fixed", depth_noise_at_1m=0.001, dropout=0.005)
        with SimDepthCamera(scene, camera_config, lambda: T) as camera:
            frame = camera.read()
        scene.close()
        result = perceive(frame.depth, frame.intrinsics, T, config)
        tracked = tracker.update(result.mask_topdown, math.radians(yaw) if k == 0 else 0.0)
        assert math.degrees(tracked) == pytest.approx(yaw, abs=1.5), k


def test_tracking_refuses_another_object():
    tracker = RotationTracker()
    tracker.update(rasterize_polygon(get_shape("l_shape_18x8").vertices, 0.003, 224), 0.0)
    with pytest.raises(InvalidInputError, match="is it the same object"):
        tracker.update(rasterize_polygon(get_shape("circle_7").vertices, 0.003, 224), 0.0)


def test_rotation_is_tracked_continuously_through_half_turns():
    shape = get_shape("rect_10x8").vertices  # near-symmetric: its axis is ambiguous by 180°
    tracker = RotationTracker()
    start = math.radians(10)
    for step in range(15):  # 15° per push, 210° in all
        theta = start + math.radians(15 * step)
        mask = rasterize_polygon(shape @ rotation_matrix(theta).T + [0.01 * step, 0.0], 0.003, 224)
        principal = mask_pose(mask, 0.003, (0.0, 0.0))[0][2]
        tracked = tracker.update(mask, principal)
        assert tracked == pytest.approx(theta, abs=math.radians(1.0)), step
    assert math.degrees(tracked) > 200  # not folded back into [-90°, 90°)


def test_a_symmetric_turn_is_told_apart_by_where_the_pusher_left_the_object():
    """A cross turned 60° looks like one turned -30°: nearest the previous θ says -30°; the
    pushed point of the object, which must end beside the pusher, says 60°."""
    cross = get_shape("cross_12").vertices
    tracker = RotationTracker()
    tracker.update(rasterize_polygon(cross, 0.003, 224), 0.0)
    contact = np.array([0.06, 0.0])  # the tip of the +x arm, pushed
    turned = rasterize_polygon(cross @ rotation_matrix(math.radians(60)).T, 0.003, 224)
    nearest = RotationTracker()
    nearest.update(rasterize_polygon(cross, 0.003, 224), 0.0)
    assert math.degrees(nearest.update(turned, 0.0)) == pytest.approx(-30, abs=1.5)
    end = rotation_matrix(math.radians(60)) @ contact  # where the arm's tip went

    def distance(theta: float) -> float:
        return float(np.linalg.norm(rotation_matrix(theta) @ contact - end))

    assert math.degrees(tracker.update(turned, 0.0, distance)) == pytest.approx(60, abs=1.5)


def timed_calls(monkeypatch: pytest.MonkeyPatch, module: object, name: str) -> list[tuple]:
    """Wrap `module.name` so that each call's (args, kwargs, seconds) is appended to the list
    returned."""
    real, calls = getattr(module, name), []

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            calls.append((args, kwargs, time.perf_counter() - start))

    monkeypatch.setattr(module, name, wrapper)
    return calls


def test_bench_perception_times_what_it_reports(capsys, monkeypatch):
    import pushbot.bench.perception as bench

    ours = timed_calls(monkeypatch, bench, "perceive_objects")
    open3d = timed_calls(monkeypatch, bench, "_open3d_baseline")
    assert main(["bench", "perception", "--repeats", "5", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frame"].startswith("real Primesense") and result["resolution"] == [640, 480]
    assert result["repeats"] == 10  # at least one timed run of each of the 10 real frames

    def variant(args: tuple, kwargs: dict) -> str:
        if len(args) > 4:  # the table plane passed in
            return "ms_per_frame_plane_known"
        return "ms_per_frame" if kwargs.get("colour") is not None else "ms_per_frame_depth_only"

    keys = ("ms_per_frame", "ms_per_frame_plane_known", "ms_per_frame_depth_only")
    # ours[0] fits the plane passed in later; then, per variant and frame, a warm-up and a run
    runs = {key: [s for a, k, s in ours[1:] if variant(a, k) == key] for key in keys}
    runs["open3d_baseline_ms_per_frame"] = [s for _, _, s in open3d]
    for key, seconds in runs.items():  # each figure is the mean of its timed runs (the gap
        assert len(seconds) == 20, key  # around each is µs; the slack is for a busy machine)
        ms = 1000 * float(np.mean(seconds[1::2]))
        assert ms <= result[key] <= ms * 1.1 + 1.0, key
    assert result["speedup_vs_open3d"] == pytest.approx(
        result["open3d_baseline_ms_per_frame"] / result["ms_per_frame"])


def test_the_simulated_rigs_own_frames_give_the_objects_pose():
    """Eye in hand end to end: the arm's pose x the mount places the camera; perception then
    finds the object where the simulator has it."""
    from pushbot.rig.build import build_rig

    rig = build_rig(Path(__file__).resolve().parents[1] / "configs" / "sim.yaml")
    with rig:
        frame = rig.camera.read()
        truth = rig.scene.object_pose()
    x0, y0, _ = rig.config.safety.workspace_min
    x1, y1, _ = rig.config.safety.workspace_max
    result = perceive(frame.depth, frame.intrinsics, frame.T_base_camera,
                      PerceptionConfig((x0, x1, y0, y1)))  # fmt: skip
    assert np.linalg.norm(result.pose[:2] - truth[:2]) < 0.003  # rect_10x8: centroid = origin
    assert abs(math.remainder(result.pose[2] - truth[2], math.pi)) < math.radians(2)
    assert result.extent_m == pytest.approx((0.10, 0.08), abs=0.006)


def test_colour_keeps_holes_of_table_and_pixels_without_depth_and_leaves_shadows_out():
    """A ring-shaped red object on a green table: the table seen through its hole stays a hole
    with colour (filled without it), its edge without depth returns is kept, and a shadow beside
    it (the table's hue, darker) is not part of it."""
    rng = np.random.default_rng(0)
    depth, T = flat_scene([(200, 260, 300, 360)])
    depth += rng.normal(0, 0.0005, depth.shape).astype(np.float32)
    hole, strip, shadow = (slice(220, 240), slice(320, 340)), (slice(200, 260), slice(300, 304)), (
        slice(200, 260), slice(362, 392))
    depth[hole] = 0.5  # the table, seen through the ring
    depth[strip] = 0.0  # no return at the object's edge
    colour = np.empty((480, 640, 3), np.uint8)
    colour[:] = (120, 220, 40)
    colour[200:260, 300:360] = (200, 40, 40)
    colour[hole] = (120, 220, 40)
    colour[shadow] = (60, 110, 20)
    colour = np.clip(colour + rng.normal(0, 3, colour.shape), 0, 255).astype(np.uint8)
    config = PerceptionConfig((-0.25, 0.25, -0.2, 0.2))
    seen = perceive(depth, K, T, config, colour=colour).mask_image > 0
    assert seen[hole].mean() < 0.1 and seen[strip].mean() > 0.8 and seen[shadow].mean() < 0.02
    depth_only = perceive(depth, K, T, config).mask_image > 0
    assert depth_only[hole].mean() > 0.9  # without colour a hole cannot be told from a gap


def test_a_small_hole_showing_the_table_stays_a_hole():
    """A 4 px hole inside a red object showing the green table at table depth: every hole pixel
    lies next to what depth found, so its colour was asked for already (with nothing left to
    ask, the colour test once crashed), and it stays a hole."""
    depth, T = flat_scene([(200, 260, 300, 360)])
    hole = (slice(228, 232), slice(328, 332))
    depth[hole] = 0.5  # the table
    colour = np.empty((480, 640, 3), np.uint8)
    colour[:] = (120, 220, 40)
    colour[200:260, 300:360] = (200, 40, 40)
    colour[hole] = (120, 220, 40)
    seen = perceive(depth, K, T, PerceptionConfig((-0.25, 0.25, -0.2, 0.2)), colour=colour)
    assert not seen.mask_image[hole].any() and seen.mask_image[215:225, 315:345].all()


@pytest.mark.parametrize("missing", [np.nan, 0.0])
def test_an_object_with_a_hole_without_depth_returns_is_perceived(missing):
    """NaN (as converted frames have) or 0 (as a RealSense reports) inside an object: no crash."""
    depth, T = flat_scene([(200, 260, 300, 360)])
    depth[215:245, 315:345] = missing
    found = perceive(depth, K, T, PerceptionConfig((-0.25, 0.25, -0.2, 0.2)))
    side = 60 * 0.48 / 525.0  # 60 px at 0.48 m: 5.5 cm, the hole filled
    assert found.area_m2 == pytest.approx(side * side, rel=0.15)


def test_the_fast_paths_give_what_the_plain_ones_do():
    """The shortcuts taken for speed: the colour test on chosen pixels, the partial-sort
    percentile, back-projection of a window, the coarse rectangle around the objects."""
    from calibration.pointcloud import check_depth, dense_planes, percentile
    from calibration.segmentation import TableColour, object_region

    rng = np.random.default_rng(4)
    rgb = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    model = TableColour(np.array([125.0, 140.0], np.float32),
                        np.array([[0.02, 0.004], [0.004, 0.01]], np.float32))  # fmt: skip
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(float)  # the whole image, the plain way
    d = lab[..., 1:] - model.mean
    plain = np.sqrt(np.einsum("...i,ij,...j->...", d, model.inverse_cov.astype(float), d))
    np.testing.assert_allclose(model.sigmas(rgb), plain, rtol=1e-4)
    picked = rng.random(rgb.shape[:2]) < 0.3  # some pixels picked out of the image
    np.testing.assert_array_equal(model.sigmas(rgb[picked]), model.sigmas(rgb)[picked])
    for sigma in (1.0, 3.0, 16.0):
        assert np.array_equal(model.unlike(rgb, sigma), model.sigmas(rgb) > sigma)
    assert model.unlike(rgb[:0, :0], 3.0).shape == (0, 0)  # no pixel asked about
    assert model.unlike(rgb.reshape(-1, 3)[:0], 3.0).shape == (0,)
    values = rng.normal(size=997).astype(np.float32)
    for q in (0.0, 50.0, 99.0, 100.0):
        assert percentile(values, q) == pytest.approx(float(np.percentile(values, q)), abs=1e-6)
    sparse = np.zeros((480, 640), np.float32)
    sparse[2::4, 2::4] = 0.8  # 6% of the pixels, none among every 4th row and column
    assert check_depth(sparse, K) is not None
    depth = rng.uniform(0.5, 1.0, (480, 640)).astype(np.float32)
    depth[::7, ::5] = 0.0  # no return: NaN in every plane
    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.3]
    window = (slice(100, 220), slice(30, 333))
    for whole, part in zip(dense_planes(depth, K, T), dense_planes(depth, K, T, window=window),
                           strict=True):  # fmt: skip
        np.testing.assert_array_equal(whole[window], part)
    high = np.zeros((240, 320), bool)
    high[50:60, 100:104] = True  # 40 samples: an object
    high[200, 10] = high[5, 300] = True  # specks: not
    rows, cols = object_region(high, 8, 6)
    assert (rows.start, rows.stop, cols.start, cols.stop) == (44, 66, 94, 110)
    assert object_region(np.zeros_like(high), 8, 6) is None
