"""The RealSense driver against a fake pyrealsense2: streams, alignment, scale, errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from fakes import fake_realsense as rs

from hardware.config import RealSenseConfig
from hardware.errors import CameraError, CameraTimeoutError, DependencyError
from hardware.realsense import RealSenseCamera


def test_streams_alignment_scale_and_intrinsics(monkeypatch):
    state = rs.install(monkeypatch)
    state.depth_scale = 0.00025
    pose = np.eye(4)
    with RealSenseCamera(RealSenseConfig(width=640, height=480, fps=30), lambda: pose) as cam:
        assert cam.serial == "123456789" and state.enabled_device == "123456789"
        assert (rs.stream.depth, 640, 480, rs.format.z16, 30) in state.streams
        assert (rs.stream.color, 640, 480, rs.format.rgb8, 30) in state.streams
        frame = cam.read(timeout=0.5)
    assert state.stopped
    assert state.aligned == 1
    k = frame.intrinsics
    assert (k.width, k.height, k.fx, k.cx) == (640, 480, 612.5, 323.2)
    assert k.distortion_model == "inverse_brown_conrady" and len(k.distortion) == 5
    assert frame.depth.dtype == np.float32 and frame.colour.shape == (480, 640, 3)
    assert frame.depth[0, 300] == pytest.approx(500 * 0.00025)
    assert frame.depth[0, 0] == 0.0  # no return stays 0
    assert frame.depth[0, -1] > 0  # aligned to colour
    assert frame.timestamp == pytest.approx(frame.frame_number * 0.0333)
    assert frame.T_base_camera is pose


def test_device_selection_by_serial(monkeypatch):
    state = rs.install(monkeypatch)
    state.serials = ["111", "222"]
    with pytest.raises(CameraError, match="2 RealSense devices connected .*set camera.serial"):
        RealSenseCamera(RealSenseConfig()).connect()
    with pytest.raises(CameraError, match="RealSense 333 not found; connected: 111, 222"):
        RealSenseCamera(RealSenseConfig(serial="333")).connect()
    cam = RealSenseCamera(RealSenseConfig(serial="222"))
    cam.connect()
    assert state.enabled_device == "222" and cam.is_connected
    state.serials = []
    with pytest.raises(CameraError, match="no RealSense device found"):
        RealSenseCamera(RealSenseConfig()).connect()


def test_timeouts_broken_frames_and_start_errors(monkeypatch):
    state = rs.install(monkeypatch)
    cam = RealSenseCamera(RealSenseConfig())
    cam.connect()
    state.timeout = True
    with pytest.raises(CameraTimeoutError, match="no frame within 0.2 s"):
        cam.read(timeout=0.2)
    state.timeout = False
    state.broken = True
    with pytest.raises(CameraError, match="broken frame"):
        cam.read()
    cam.disconnect()
    state.start_error = "Couldn't resolve requests"
    with pytest.raises(CameraError, match="cannot stream 640x480 at 30 fps"):
        RealSenseCamera(RealSenseConfig()).connect()


def test_read_latest_takes_the_newest_queued_frame(monkeypatch):
    state = rs.install(monkeypatch)
    cam = RealSenseCamera(RealSenseConfig())
    cam.connect()
    state.queued = 3
    first = state.frame_number
    frame = cam.read_latest()
    assert frame.frame_number == first + 3 and state.queued == 0
    assert cam.read_latest().frame_number == first + 4  # nothing queued: waits for the next


def test_missing_sdk_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(DependencyError, match=r"pip install 'pushbot\[realsense\]'"):
        RealSenseCamera(RealSenseConfig()).connect()
