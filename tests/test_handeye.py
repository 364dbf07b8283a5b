"""Hand-eye calibration: in the pybullet stand-in against its known mount, and synthetic cases."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.board import Board, Detection
from calibration.files import load_handeye
from calibration.handeye import BoardView, angle_deg, board_pose, solve_handeye
from hardware.errors import InvalidInputError
from hardware.types import Intrinsics
from pushbot.cli import main
from pushbot.rig.build import load_rig_config

SIM = Path(__file__).resolve().parents[1] / "configs" / "sim.yaml"
K = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)


@pytest.mark.slow
def test_simulated_eye_in_hand_recovers_the_true_mount(tmp_path, capsys):
    out = tmp_path / "handeye.yaml"
    assert main(["calibrate", "handeye", "--config", str(SIM), "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    truth = load_rig_config(SIM).camera.T_mount_camera.matrix()
    found = load_handeye(out, image_size=(640, 480))
    assert found.setup == "eye_in_hand"
    assert np.linalg.norm(found.transform[:3, 3] - truth[:3, 3]) < 0.002  # 2 mm
    assert angle_deg(found.transform[:3, :3], truth[:3, :3]) < 0.5
    residuals = report["residuals"]
    assert residuals["views"] >= 8 and residuals["board_translation_max_mm"] < 2.0
    assert residuals["true_mount_error_mm"] < 2.0


def synthetic_views(setup: str, X: np.ndarray, Y: np.ndarray, one_axis: bool, noise: float):
    """Board views projected through a known mount X and board pose Y (see solve_handeye)."""
    board = Board.parse("chessboard:9x6:0.02")
    rng = np.random.default_rng(0)
    views = []
    for _ in range(10):
        if one_axis:
            R = Rotation.from_euler("xz", [180, rng.uniform(-40, 40)], degrees=True)
        else:
            R = Rotation.from_euler("xyz", [180 + rng.uniform(-25, 25), rng.uniform(-25, 25),
                                            rng.uniform(-40, 40)], degrees=True)  # fmt: skip
        T_base_tool = np.eye(4)
        T_base_tool[:3, :3] = R.as_matrix()
        T_base_tool[:3, 3] = [0.3 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                              0.25 + rng.uniform(-0.03, 0.03)]  # fmt: skip
        if setup == "eye_in_hand":
            T_camera_board = np.linalg.inv(T_base_tool @ X) @ Y
        else:
            T_camera_board = np.linalg.inv(X) @ T_base_tool @ Y
        rvec, _ = cv2.Rodrigues(T_camera_board[:3, :3])
        obj = board.corner_grid()
        img, _ = cv2.projectPoints(obj.astype(np.float64), rvec, T_camera_board[:3, 3], K.matrix(),
                                   np.zeros(5))  # fmt: skip
        img = img.reshape(-1, 2) + rng.normal(0, noise, (len(obj), 2))
        detection = Detection(img.astype(np.float32), obj)
        T_seen, rms = board_pose(detection, K)
        views.append(BoardView(T_base_tool, detection, T_seen, rms))
    return views


def test_synthetic_eye_to_hand_with_tilted_tool_poses():
    X = np.eye(4)  # T_base_camera: above the cell, looking down
    X[:3, :3] = Rotation.from_euler("xyz", [180, 5, 10], degrees=True).as_matrix()
    X[:3, 3] = [0.35, 0.05, 0.8]
    Y = np.eye(4)  # T_tool_board: the board held under the tool, facing down
    Y[:3, :3] = Rotation.from_euler("z", 20, degrees=True).as_matrix()
    Y[:3, 3] = [-0.08, -0.05, 0.03]
    views = synthetic_views("eye_to_hand", X, Y, one_axis=False, noise=0.1)
    result = solve_handeye(views, K, "eye_to_hand", "tsai")
    assert np.linalg.norm(result.transform[:3, 3] - X[:3, 3]) < 0.002
    assert angle_deg(result.transform[:3, :3], X[:3, :3]) < 0.1


def test_one_axis_motion_needs_the_board_height():
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    X[:3, 3] = [0.07, 0.0, -0.10]
    Y = np.eye(4)
    Y[:3, :3] = np.diag([1.0, -1.0, -1.0])  # face up on the table
    Y[:3, 3] = [0.3, -0.05, 0.002]
    views = synthetic_views("eye_in_hand", X, Y, one_axis=True, noise=0.1)
    with pytest.raises(InvalidInputError, match="one axis only"):
        solve_handeye(views, K, "eye_in_hand", "park")
    result = solve_handeye(views, K, "eye_in_hand", "park", board_height=0.002)
    assert np.linalg.norm(result.transform[:3, 3] - X[:3, 3]) < 0.002
    assert angle_deg(result.transform[:3, :3], X[:3, :3]) < 0.5
    with pytest.raises(InvalidInputError, match="unknown hand-eye method"):
        solve_handeye(views, K, "eye_in_hand", "magic", board_height=0.002)
    with pytest.raises(InvalidInputError, match="needs 4"):
        solve_handeye(views[:3], K, "eye_in_hand", "park", board_height=0.002)


def test_a_mirrored_board_frame_and_a_bad_fit(tmp_path):
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    X[:3, 3] = [0.07, 0.0, -0.10]
    Y = np.eye(4)  # the board's z up: the corner order mirrored
    Y[:3, 3] = [0.3, -0.05, 0.002]
    views = synthetic_views("eye_in_hand", X, Y, one_axis=True, noise=0.1)
    result = solve_handeye(views, K, "eye_in_hand", "daniilidis", board_height=0.002)
    assert np.linalg.norm(result.transform[:3, 3] - X[:3, 3]) < 0.002
    # the corners of one view assigned to the wrong arm pose: no mount fits all views
    broken = list(views)
    broken[3] = BoardView(views[7].T_base_tool, views[3].detection, views[3].T_camera_board, 0.1)
    broken[7] = BoardView(views[3].T_base_tool, views[7].detection, views[7].T_camera_board, 0.1)
    with pytest.raises(InvalidInputError, match="hand-eye did not fit"):
        solve_handeye(broken, K, "eye_in_hand", "daniilidis", board_height=0.002)


def test_the_command_refuses_eye_to_hand_and_bad_values(tmp_path, capsys):
    import yaml

    doc = yaml.safe_load(SIM.read_text())
    doc["camera"]["mount"] = "fixed"
    (tmp_path / "fixed.yaml").write_text(yaml.safe_dump(doc))
    out = tmp_path / "he.yaml"
    assert main(["calibrate", "handeye", "--config", str(tmp_path / "fixed.yaml"), "--out",
                 str(out)]) == 2  # fmt: skip
    assert "Eye to hand needs the board held by the tool" in capsys.readouterr().err
    for extra, message in ((["--board-thickness", "nan"], "--board-thickness"),
                           (["--seed", "-1"], "--seed"), (["--poses", "2"], "--poses"),
                           (["--board", "chessboard:2x2:0.02"], "3 to 60")):  # fmt: skip
        assert main(["calibrate", "handeye", "--config", str(SIM), "--out", str(out), *extra]) == 2
        assert message in capsys.readouterr().err
    assert main(["calibrate", "handeye", "--config", str(SIM), "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert not out.exists()


def test_the_rig_uses_a_handeye_file_named_in_its_config(tmp_path):
    import yaml

    from calibration.files import HandEyeCalibration, save_handeye
    from pushbot.rig.build import build_rig

    T = np.eye(4)
    T[:3, 3] = [0.05, 0.01, -0.12]
    save_handeye(tmp_path / "he.yaml", HandEyeCalibration("eye_in_hand", T, (640, 480), "t"))
    doc = yaml.safe_load(SIM.read_text())
    doc["camera"]["handeye"] = "he.yaml"
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(doc))
    with build_rig(tmp_path / "rig.yaml") as rig:
        frame = rig.camera.read()
        expected = rig.pusher.tool_pose().matrix() @ T
    assert np.allclose(frame.T_base_camera, expected, atol=1e-9)
