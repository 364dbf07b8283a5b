"""Calibration: boards, intrinsics on the real chessboard set, files and their validation."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calibration.board import Board
from calibration.files import (
    HandEyeCalibration,
    load_handeye,
    load_intrinsics,
    load_pose,
    save_handeye,
)
from calibration.intrinsics import calibrate_intrinsics
from hardware.errors import ConfigError, InvalidInputError
from pushbot.cli import main

REAL = Path(__file__).resolve().parent / "data" / "real"
CHESS = REAL / "chessboard_9x6"
REFERENCE = {"fx": 519.40, "fy": 519.64, "cx": 315.68, "cy": 249.73}  # its SOURCE.md


def test_board_specs():
    board = Board.parse("chessboard:9x6:0.025")
    assert (board.kind, board.cols, board.rows, board.square) == ("chessboard", 9, 6, 0.025)
    charuco = Board.parse("charuco:7x5:0.04:0.03:DICT_5X5_100")
    assert charuco.marker == 0.03 and charuco.dictionary == "DICT_5X5_100"
    for bad in ("chess:9x6:0.02", "chessboard:9:0.02", "chessboard:9x6", "charuco:7x5:0.04:0.05",
                "charuco:7x5:0.04:0.03:DICT_NOPE", "chessboard:1x6:0.02"):  # fmt: skip
        with pytest.raises(InvalidInputError, match="board"):
            Board.parse(bad)


def test_intrinsics_on_the_real_chessboard_set_match_the_reference():
    result = calibrate_intrinsics(sorted(CHESS.glob("*.jpg")), Board.parse("chessboard:9x6:0.025"))
    k = result.intrinsics
    for name, ref in REFERENCE.items():
        assert abs(getattr(k, name) - ref) / ref < 0.005  # the 0.5%
    assert result.rms_px < 0.3 and len(result.per_image_px) == 25 and not result.rejected
    assert (k.width, k.height) == (640, 512)


def test_blurred_and_boardless_images_are_rejected_with_the_reason(tmp_path):
    for path in sorted(CHESS.glob("*.jpg"))[:5]:
        shutil.copy(path, tmp_path / path.name)
    sharp = cv2.imread(str(CHESS / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(tmp_path / "blurred.jpg"), cv2.GaussianBlur(sharp, (31, 31), 12))
    blank = np.random.default_rng(0).integers(0, 255, sharp.shape, dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "noise.jpg"), blank)
    cv2.imwrite(str(tmp_path / "small.jpg"), sharp[:200, :200])
    (tmp_path / "broken.jpg").write_bytes(b"not a jpeg")
    out = tmp_path / "intrinsics.yaml"
    code = main(["calibrate", "intrinsics", "--images", str(tmp_path / "*.jpg"), "--board",
                 "chessboard:9x6:0.025", "--out", str(out), "--json"])  # fmt: skip
    assert code == 0
    calibration = load_intrinsics(out, image_size=(640, 512))
    assert calibration.residuals["rms_px"] < 0.3
    assert calibration.intrinsics.distortion_model == "brown_conrady"
    result = calibrate_intrinsics(
        sorted(tmp_path.glob("*.jpg")), Board.parse("chessboard:9x6:0.025")
    )
    assert result.rejected["blurred.jpg"].startswith("blurred")
    assert result.rejected["noise.jpg"] == "no board found"
    assert result.rejected["small.jpg"].startswith("size 200x200 differs")
    assert result.rejected["broken.jpg"] == "not a readable image"


def test_intrinsics_json_report_keys(tmp_path, capsys):
    out = tmp_path / "k.yaml"
    assert main(["calibrate", "intrinsics", "--images", str(CHESS / "left0*.jpg"), "--board",
                 "chessboard:9x6:0.025", "--out", str(out), "--json"]) == 0  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    for key in ("rms_px", "fx", "fy", "cx", "cy", "used_images", "rejected"):
        assert key in report
    assert len(report["used_images"]) == 9


def test_charuco_intrinsics_from_synthetic_views(tmp_path):
    board = Board.parse("charuco:7x5:0.04:0.03")
    pattern = board.render(pixels_per_square=60)
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    # the rendered image's pixel (u, v) is the board point ((u - m), (v - m)) * square / 60
    margin = 60
    metres = board.square / 60
    to_board = np.array([[metres, 0, -margin * metres], [0, metres, -margin * metres], [0, 0, 1]])
    rng = np.random.default_rng(1)
    paths = []
    for i in range(8):
        rvec = rng.uniform(-0.35, 0.35, 3)
        R, _ = cv2.Rodrigues(rvec)
        t = np.array([-0.14 + rng.uniform(-0.03, 0.03), -0.1 + rng.uniform(-0.03, 0.03), 0.55])
        H = K @ np.c_[R[:, :2], t] @ to_board
        view = cv2.warpPerspective(pattern, H, (640, 480), borderValue=255)
        path = tmp_path / f"charuco_{i}.png"
        cv2.imwrite(str(path), view)
        paths.append(path)
    result = calibrate_intrinsics(paths, board)
    assert len(result.per_image_px) >= 6
    assert abs(result.intrinsics.fx - 600) / 600 < 0.01
    assert abs(result.intrinsics.cx - 320) < 5 and result.rms_px < 0.5


def test_calibration_files_are_validated(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [0.07, 0.0, -0.1]
    path = tmp_path / "he.yaml"
    save_handeye(path, HandEyeCalibration("eye_in_hand", T, (640, 480), "test", {"x": 1.0}))
    loaded = load_handeye(path, image_size=(640, 480))
    assert np.allclose(loaded.transform, T) and loaded.created.endswith("Z")
    with pytest.raises(ConfigError, match="calibrated for 640x480, but the images are 1280x720"):
        load_handeye(path, image_size=(1280, 720))
    doc = yaml.safe_load(path.read_text())
    doc["T_tool_camera"][0][0] = 1.5  # stretched: not a rotation
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="not a rigid transform .*orthonormal"):
        load_handeye(path)
    path.write_text("kind: intrinsics\nformat_version: 1\n")
    with pytest.raises(ConfigError, match="image_size must be"):
        load_intrinsics(path)
    path.write_text(": [broken")
    with pytest.raises(ConfigError, match="not a readable YAML"):
        load_handeye(path)
    path.write_text("kind: handeye\nformat_version: 9\n")
    with pytest.raises(ConfigError, match="format_version 9"):
        load_handeye(path)


def test_intrinsics_files_must_hold_a_usable_model(tmp_path):
    good = {"kind": "intrinsics", "format_version": 1, "image_size": [640, 480],
            "camera_matrix": [[525, 0, 319.5], [0, 525, 239.5], [0, 0, 1]],
            "distortion": [0.1, -0.2, 0.0, 0.0, 0.05]}  # fmt: skip
    path = tmp_path / "k.yaml"
    path.write_text(yaml.safe_dump(good))
    assert load_intrinsics(path).intrinsics.distortion[0] == 0.1
    cases = [
        ({"distortion": [0.1, 0.2, 0.3]}, "3 distortion coefficients"),
        ({"camera_matrix": [[525, 0, 5000], [0, 525, 239.5], [0, 0, 1]]}, "off the image"),
        ({"camera_matrix": [[1e-300, 0, 319.5], [0, 525, 239.5], [0, 0, 1]]}, "fx, fy of 1-1e5"),
        ({"camera_matrix": [[525, 0, 319.5], [3, 525, 239.5], [0, 0, 1]]}, "is not"),
        ({"distortion_model": "kannala_brandt4"}, "distortion_model 'kannala_brandt4'"),
    ]
    for change, message in cases:
        path.write_text(yaml.safe_dump(good | change))
        with pytest.raises(ConfigError, match=message):
            load_intrinsics(path)


def test_repeated_views_and_a_minority_size_are_rejected(tmp_path):
    one = cv2.imread(str(CHESS / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    for i in range(4):
        cv2.imwrite(str(tmp_path / f"same{i}.png"), one)
    big = cv2.resize(cv2.imread(str(CHESS / "left02.jpg"), cv2.IMREAD_GRAYSCALE), (1280, 1024))
    cv2.imwrite(str(tmp_path / "a_big.png"), big)  # sorts first; its size is the odd one out
    for name in ("left03.jpg", "left04.jpg", "left05.jpg"):
        shutil.copy(CHESS / name, tmp_path / name)
    result = calibrate_intrinsics(sorted(tmp_path.iterdir()), Board.parse("chessboard:9x6:0.025"))
    assert result.rejected["a_big.png"].startswith("size 1280x1024 differs from 640x512")
    assert [result.rejected[f"same{i}.png"] for i in (1, 2, 3)] == [
        "the same view as same0.png"
    ] * 3
    assert len(result.per_image_px) == 4


def test_camera_pose_files(tmp_path):
    tf = load_pose(REAL / "tabletop_depth" / "primesense.tf")
    text = tmp_path / "pose.txt"
    text.write_text("\n".join(" ".join(str(v) for v in row) for row in tf))
    assert np.allclose(load_pose(text), tf)
    as_yaml = tmp_path / "pose.yaml"
    as_yaml.write_text(yaml.safe_dump({"T_world_camera": tf.tolist()}))
    assert np.allclose(load_pose(as_yaml), tf)
    text.write_text("1 0 0 0\n0 2 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(ConfigError, match="not a rigid transform"):
        load_pose(text)
    text.write_text("hello")
    with pytest.raises(ConfigError, match="not a camera pose"):
        load_pose(text)
