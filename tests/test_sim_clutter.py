"""A simulated table with several objects (`scene.others`): the camera sees each, the pushed
object pushes the others physically (faces meeting, not its invisible tip stops), their poses
read back in their polygons' frames, and bad entries fail in one line naming the key."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon
from support import write_sim_config

from hardware.config import HomeConfig
from hardware.errors import ConfigError
from hardware.types import PushCommand
from pushbot.rig.build import build_rig, load_rig_config
from sim_backend.config import OtherObjectConfig, SceneConfig, SimCameraConfig, SimPusherConfig
from sim_backend.physics import OBJECT_RGBA
from sim_backend.shapes import Shape, get_shape, load_polygon_file
from sim_backend.sim_arm import SimArmPusher
from sim_backend.sim_camera import SimDepthCamera
from sim_backend.sim_scene import OTHER_RGBA, TABLE_RGBA, SimScene

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
#: The object's top at rest: 2 mm support spheres, sunk 0.1 mm, then its height.
LIFT = 2 * 0.001 - 1e-4
#: rect_10x8 at (0.42, 0): its -x face at x = 0.37, its +x face at 0.47.
MAIN = SceneConfig(shape="rect_10x8", pose=(0.42, 0.0, 0.0))
#: The arm pushes it +x: the tip meets the -x face, then travels 0.385 - (0.37 - r) = 19.75 mm.
PUSH = PushCommand(start=(0.355, 0.0), end=(0.385, 0.0), push_z=0.012, approach_z=0.06,
                   speed=0.02, travel_speed=0.05)  # fmt: skip
PUSH_TRAVEL = 0.385 - (0.37 - 0.00475)


def bar_file(tmp_path: Path) -> Path:
    """A 4 x 16 cm bar whose polygon frame is at one corner (its centroid at (0.02, 0.08))."""
    path = tmp_path / "bar.json"
    vertices = [[0.0, 0.0], [0.04, 0.0], [0.04, 0.16], [0.0, 0.16]]
    path.write_text(json.dumps({"name": "bar", "vertices": vertices}))
    return path


def placed(shape: Shape, pose: tuple[float, float, float]) -> np.ndarray:
    """The shape's vertices on the table at a config pose (x, y m, yaw deg)."""
    c, s = math.cos(math.radians(pose[2])), math.sin(math.radians(pose[2]))
    return shape.vertices @ np.array([[c, s], [-s, c]]) + pose[:2]


def looking_down(x: float, y: float, height: float) -> np.ndarray:
    """T_base_camera of a camera above (x, y) looking straight down (image x = base +x)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [x, y, height]
    return T


def image_region(corners: np.ndarray, z: float, T: np.ndarray, camera: SimDepthCamera,
                 grow_px: float) -> np.ndarray:  # fmt: skip
    """The pixels whose centres lie inside the table polygon `corners` at height z as the
    camera projects it, grown (or shrunk, negative) by `grow_px`."""
    k = camera.intrinsics
    points = np.linalg.inv(T) @ np.c_[corners, np.full(len(corners), z), np.ones(len(corners))].T
    u = k.fx * points[0] / points[2] + k.cx
    v = k.fy * points[1] / points[2] + k.cy
    region = Polygon(np.c_[u, v]).buffer(grow_px, join_style="mitre")
    cols, rows = np.meshgrid(np.arange(k.width), np.arange(k.height))
    return shapely.contains_xy(region, cols, rows)


def test_the_palette_is_distinct_from_the_table_the_object_and_itself():
    colours = [np.array(c[:3]) for c in (TABLE_RGBA, OBJECT_RGBA, *OTHER_RGBA)]
    gaps = [np.abs(a - b).sum() for i, a in enumerate(colours) for b in colours[i + 1 :]]
    assert min(gaps) > 0.55  # the table and the object differ by 0.6


def test_the_camera_sees_every_object_above_the_table_in_depth_and_colour(tmp_path):
    bar = (0.40, 0.08, 30.0)  # 2 cm beside the main object's +y face at its nearest
    other = OtherObjectConfig(polygon=str(bar_file(tmp_path)), pose=bar, height=0.035, mass=0.3)
    scene = SimScene(SceneConfig(shape="rect_10x8", pose=(0.42, -0.03, 0.0), others=(other,)))
    try:
        T = looking_down(0.42, 0.02, 0.5)
        config = SimCameraConfig(mount="fixed", width=320, height=240, fx=300.0, fy=300.0)
        with SimDepthCamera(scene, config, lambda: T) as camera:
            frame = camera.read()
        objects = {
            "main": (placed(get_shape("rect_10x8"), (0.42, -0.03, 0.0)), LIFT + 0.02),
            # (its supports sink 0.15 mm: 0.3 kg on the table's stiffness for the 0.2 kg object)
            "bar": (placed(load_polygon_file(tmp_path / "bar.json"), bar), LIFT + 0.035),
        }
        colours, covered = {}, np.zeros(frame.depth.shape, dtype=bool)
        for name, (corners, top) in objects.items():
            inside = image_region(corners, top, T, camera, grow_px=-1.5)
            assert inside.sum() > 300, name
            depth = frame.depth[inside]
            # every pixel of its footprint shows its top, 0.5 m - top from the camera
            assert np.mean(np.abs(depth - (0.5 - top)) < 1.5e-3) > 0.99, (name, np.median(depth))
            colours[name] = frame.colour[inside].astype(float).mean(axis=0)
            covered |= image_region(corners, top, T, camera, grow_px=2.0)
        table = frame.depth[~covered]  # everything else is table, 0.5 m down
        assert np.mean(np.abs(table - 0.5) < 1e-3) > 0.999
        table_colour = np.median(frame.colour[~covered].astype(float), axis=0)
        for name, colour in colours.items():
            assert np.abs(colour - table_colour).sum() > 100, (name, colour, table_colour)
        assert np.abs(colours["main"] - colours["bar"]).sum() > 100, colours
        assert colours["bar"][2] > colours["bar"][0] + 60  # the first other is blue
    finally:
        scene.close()


def test_other_poses_are_in_each_polygon_frame_not_the_centre_of_mass(tmp_path):
    bar = OtherObjectConfig(polygon=str(bar_file(tmp_path)), pose=(0.30, 0.10, 120.0))
    disk = OtherObjectConfig(shape="circle_7", pose=(0.55, -0.12, -45.0), mass=0.05)
    scene = SimScene(replace_others(MAIN, bar, disk))
    try:
        poses = scene.other_poses()
        assert len(poses) == 2
        for pose, config in zip(poses, (bar, disk), strict=True):
            x, y, yaw = config.pose
            assert pose[:2] == pytest.approx([x, y], abs=2e-4)
            assert math.degrees(pose[2]) == pytest.approx(yaw, abs=0.1)
        assert scene.object_pose() == pytest.approx([0.42, 0.0, 0.0], abs=2e-4)
    finally:
        scene.close()


def replace_others(scene: SceneConfig, *others: OtherObjectConfig) -> SceneConfig:
    return SceneConfig(shape=scene.shape, pose=scene.pose, others=others)


def pushed(gap: float) -> tuple[SimScene, np.ndarray, np.ndarray]:
    """The arm pushes the main object 19.75 mm +x towards an 18 x 5 cm bar lying across its
    path `gap` beyond its +x face; returns the scene and the bar's pose before and after."""
    bar = OtherObjectConfig(shape="rect_18x5", pose=(0.47 + gap + 0.025, 0.0, 90.0))
    scene = SimScene(replace_others(MAIN, bar))
    arm = SimArmPusher(scene, SimPusherConfig(home=HomeConfig((0.3, 0.0, 0.25))))
    arm.connect()
    (before,) = scene.other_poses()
    arm.push(PUSH)
    (after,) = scene.other_poses()
    return scene, before, after


def test_the_pushed_object_pushes_another_it_runs_into():
    scene, before, after = pushed(gap=0.005)
    try:
        main = scene.object_pose()
        assert main[0] - 0.42 == pytest.approx(PUSH_TRAVEL, abs=0.002)
        # it met the bar after 5 mm and pushed it the rest of the way, face against face
        assert after[0] - before[0] == pytest.approx(PUSH_TRAVEL - 0.005, abs=0.002)
        assert (after[0] - 0.025) - (main[0] + 0.05) == pytest.approx(0.0, abs=1e-3)
        assert abs(after[1] - before[1]) < 1e-3 and abs(after[2] - before[2]) < math.radians(1)
    finally:
        scene.close()


def test_an_object_is_pushed_only_when_the_faces_meet():
    """The main object's tip stops reach 15 mm beyond its footprint, 2-5 mm up; they pass under
    the bar's sides (which collide from 6 mm up) instead of shoving it from 15 mm away."""
    scene, before, after = pushed(gap=0.02)
    try:
        assert scene.object_pose()[0] - 0.42 == pytest.approx(PUSH_TRAVEL, abs=0.002)
        assert after == pytest.approx(before, abs=2e-4)  # 0.25 mm short of touching
    finally:
        scene.close()


def test_snapshot_and_restore_cover_the_other_objects():
    scene, before, after = pushed(gap=0.005)
    try:
        assert after[0] - before[0] > 0.01
        pushed_state = scene.snapshot()
        scene.world.set_pose(np.array([0.2, -0.3, 0.0]))
        scene.others[0].set_pose(np.array([0.2, 0.3, 0.0]))
        scene.restore(pushed_state)
        assert scene.other_poses()[0] == pytest.approx(after, abs=1e-9)
        for _ in range(24):  # and it stays at rest there
            scene.step()
        assert scene.other_poses()[0] == pytest.approx(after, abs=2e-4)
    finally:
        scene.close()


def test_a_config_with_others_loads_through_the_rig_loader_and_builds(tmp_path):
    assert load_rig_config(CONFIGS / "sim.yaml").scene.others == ()  # shipped: one object
    others = [
        {"shape": "circle_7", "pose": [0.42, 0.12, 0.0]},
        {"polygon": str(bar_file(tmp_path)), "pose": [0.30, -0.15, 10.0], "height": 0.03,
         "mass": 0.1},
    ]  # fmt: skip
    path = write_sim_config(tmp_path / "clutter.yaml", others)
    config = load_rig_config(path)
    assert config.scene.others == (
        OtherObjectConfig(shape="circle_7", pose=(0.42, 0.12, 0.0)),
        OtherObjectConfig(polygon=str(tmp_path / "bar.json"), pose=(0.30, -0.15, 10.0),
                          height=0.03, mass=0.1),
    )  # fmt: skip
    with build_rig(path) as rig:
        poses = rig.scene.other_poses()
        rig.pusher.home()
    assert [p[:2] for p in poses] == [
        pytest.approx([0.42, 0.12], abs=2e-4), pytest.approx([0.30, -0.15], abs=2e-4)
    ]  # fmt: skip


def refusal(path: Path, build: bool = False) -> str:
    with pytest.raises(ConfigError) as err:
        if build:
            build_rig(path)
        else:
            load_rig_config(path)
    message = str(err.value)
    assert "\n" not in message, message
    return message


def test_overlapping_footprints_are_refused_in_one_line_naming_both(tmp_path):
    # a disk 7 cm across, its centre 6 cm from the 10 x 8 cm object's: they overlap
    path = write_sim_config(tmp_path / "a.yaml", [{"shape": "circle_7", "pose": [0.48, 0.0, 0.0]}])
    message = refusal(path, build=True)
    assert message.startswith(f"{path}: scene.others[0].pose: scene.others[0] (shape 'circle_7'")
    assert "overlaps the object (scene.shape 'rect_10x8')" in message

    others = [{"shape": "square_9", "pose": [0.42, 0.15, 0.0]},
              {"shape": "circle_7", "pose": [0.60, 0.0, 0.0]},
              {"shape": "rect_12x6", "pose": [0.46, 0.19, 45.0]}]  # fmt: skip
    path = write_sim_config(tmp_path / "b.yaml", others)
    message = refusal(path, build=True)
    assert message.startswith(f"{path}: scene.others[2].pose: scene.others[2] (shape 'rect_12x6'")
    assert "overlaps scene.others[0] (shape 'square_9' at [0.42, 0.15, 0.0])" in message

    # faces that only touch are not an overlap
    touching = [{"shape": "rect_10x8", "pose": [0.52, 0.0, 0.0]}]
    with build_rig(write_sim_config(tmp_path / "c.yaml", touching)) as rig:
        assert len(rig.scene.other_poses()) == 1


DISK = {"shape": "circle_7", "pose": [0.42, 0.15, 0.0]}
BAD_OTHERS = {
    "unknown key": ([DISK, {**DISK, "colour": "red"}], "scene.others[1]: unknown key 'colour'"),
    "two pose values": ([{"shape": "circle_7", "pose": [0.4, 0.1]}],
                        "scene.others[0].pose: expected 3 values, got 2"),
    "pose off the table": ([{"shape": "circle_7", "pose": [0.4, 2.5, 0.0]}],
                           "scene.others[0].pose: x, y within ±2 m"),
    "pose not numbers": ([{"shape": "circle_7", "pose": [0.4, "left", 0.0]}],
                         "scene.others[0].pose[1]: expected a number"),
    "no pose": ([{"shape": "circle_7"}], "scene.others[0].pose: missing"),
    "no shape": ([{"pose": [0.4, 0.1, 0.0]}], "scene.others[0].shape: missing"),
    "shape and polygon": ([{**DISK, "polygon": "x.json"}], "scene.others[0].polygon: give either"),
    "too low": ([{**DISK, "height": 0.005}], "scene.others[0].height: must be within 0.01"),
    "too heavy": ([{**DISK, "mass": 2.5}], "scene.others[0].mass: 2.5 kg is more than 10 x"),
    "not a mapping": ([[0.4, 0.1, 0.0]], "scene.others[0]: expected a mapping"),
    "not a list": ({"shape": "circle_7"}, "scene.others: expected a list"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD_OTHERS))
def test_a_bad_others_entry_is_refused_in_one_line_with_its_key(tmp_path, case):
    others, expected = BAD_OTHERS[case]
    path = write_sim_config(tmp_path / "bad.yaml", others)
    message = refusal(path)
    assert message.startswith(f"{path}: {expected}"), message


def test_an_unknown_shape_or_polygon_among_the_others_is_refused_when_built(tmp_path):
    path = write_sim_config(tmp_path / "a.yaml", [DISK, {"shape": "nope", "pose": [0.3, 0, 0]}])
    assert refusal(path, build=True).startswith(f"{path}: scene.others[1].shape: unknown shape")
    missing = tmp_path / "missing.json"
    path = write_sim_config(tmp_path / "b.yaml", [{"polygon": str(missing), "pose": [0.3, 0, 0]}])
    assert refusal(path, build=True).startswith(f"{path}: scene.others[0].polygon: {missing}")
