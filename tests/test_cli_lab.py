"""Commands as an operator runs them on the lab rig and its data: `pushbot hw check` and `hw move`
on `configs/lab.yaml` (the RealSense and xArm SDKs faked, everything above them real),
`pushbot evaluate perception` on the real recordings against what docs/perception.md says, and
the port checks the UI and the viewer make before serving."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
from fakes import fake_realsense, fake_xarm

from hardware.errors import InvalidInputError
from pushbot.cli import main
from pushbot.net import check_port_free
from pushbot.ui.server import check_port

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "configs" / "lab.yaml"


@pytest.fixture
def lab(monkeypatch):
    """The SDKs faked for one test: the fake xArm class (its instances) and the camera state."""
    return fake_xarm.install(monkeypatch), fake_realsense.install(monkeypatch)


def moves(arm: type[fake_xarm.FakeXArmAPI]) -> list[tuple]:
    return [c[1] for sdk in arm.instances for c in sdk.calls if c[0] == "set_position"]


def test_hw_check_on_the_lab_config_reports_both_devices_and_moves_nothing(lab, capsys):
    arm, camera = lab
    assert main(["hw", "check", "--config", str(LAB), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    cam, pusher = report["camera"], report["pusher"]
    assert cam["type"] == "realsense" and (cam["width"], cam["height"]) == (640, 480)
    assert (cam["fx"], cam["fy"], cam["cx"], cam["cy"]) == (612.5, 611.8, 323.2, 238.3)
    assert cam["distortion_model"] == "inverse_brown_conrady"
    assert cam["depth"]["median_m"] == pytest.approx(0.5)  # 500 units x the 1 mm depth scale
    assert pusher["type"] == "xarm" and pusher["moved"] is False and pusher["estopped"] is False
    pose = pusher["tool_pose"]  # the controller's mm and degrees, in m and degrees
    assert [pose["x_m"], pose["y_m"], pose["z_m"]] == pytest.approx([0.2015, 0.0, 0.1405])
    assert (pose["roll_deg"], pose["pitch_deg"]) == pytest.approx((180.0, 0.0))
    (sdk,) = arm.instances
    assert sdk.port == "192.168.1.185" and moves(arm) == []
    assert not sdk.connected and camera.stopped  # both let go again
    assert sdk.controller == fake_xarm.CONTROLLER  # the controller put back as it was found

    assert main(["hw", "check", "--config", str(LAB)]) == 0
    out = capsys.readouterr().out
    assert "realsense: 640x480" in out and "xarm: tool at (0.2015, 0.0000, 0.1405) m" in out
    assert "(nothing moved)" in out and moves(arm) == []


def test_hw_check_with_move_sends_the_arm_home_in_mm(lab, capsys):
    arm, _ = lab
    assert main(["hw", "check", "--config", str(LAB), "--move", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["pusher"]["moved"] is True
    *way, home = moves(arm)
    assert home == pytest.approx((300.0, 0.0, 250.0, 180.0, 0.0, 0.0))  # configs/lab.yaml home
    assert all(z >= 140.5 for _, _, z, *_ in way)  # on the way, never below where it started
    pose = report["pusher"]["tool_pose"]
    assert [pose["x_m"], pose["y_m"], pose["z_m"]] == pytest.approx([0.30, 0.0, 0.25])


def test_hw_move_on_the_lab_config_goes_where_asked_and_refuses_below_the_table(lab, capsys):
    arm, _ = lab
    assert main(["hw", "move", "--config", str(LAB), "--to", "0.40", "0.05", "0.15", "--yaw", "30",
                 "--json"]) == 0  # fmt: skip
    reached = json.loads(capsys.readouterr().out)["tool_pose"]
    assert [reached["x_m"], reached["y_m"], reached["z_m"]] == pytest.approx([0.40, 0.05, 0.15])
    assert reached["yaw_deg"] == pytest.approx(30.0)
    ((target, options),) = [(c[1], c[2]) for c in arm.instances[-1].calls
                            if c[0] == "set_position"]  # fmt: skip
    assert target == pytest.approx((400.0, 50.0, 150.0, 180.0, 0.0, 30.0))  # mm and degrees
    assert options["speed"] == pytest.approx(50.0) and options["wait"] is True  # travel_speed
    assert options["is_radian"] is False

    for to, why in ((["0.40", "0.05", "0.001"], "below the table clearance"),
                    (["0.90", "0.0", "0.15"], "workspace")):  # fmt: skip
        before = len(moves(arm))
        assert main(["hw", "move", "--config", str(LAB), "--to", *to]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "nothing moved" in err and why in err
        assert len(moves(arm)) == before  # the arm was never told to move


@pytest.mark.slow
def test_evaluate_perception_gives_the_figures_the_docs_give(capsys):
    """docs/perception.md, "Measured": held out 0.882, 0.921, 0.936, 0.854, 0.904 (mean 0.899,
    worst 0.854), depth only 0.869 / 0.821, tuned on 0.907 / 0.772, leave-one-out 0.899, and
    the intrinsics within 0.002% of OpenCV's reference at 0.149 px RMS."""
    assert main(["evaluate", "perception", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    intrinsics, masks = report["intrinsics"], report["masks"]
    assert intrinsics["used"] == intrinsics["images"] == 25
    assert intrinsics["max_error_percent"] < 0.005 and intrinsics["rms_px"] == pytest.approx(
        0.149, abs=0.002
    )
    held_out = masks["colour_and_depth"]["held_out"]
    ious = [f["iou"] for f in held_out["frames"]]
    assert [f["set"] for f in held_out["frames"]] == ["clutter_primesense"] * 5
    assert ious == pytest.approx([0.882, 0.921, 0.936, 0.854, 0.904], abs=0.005)
    assert held_out["mean_iou"] == pytest.approx(0.899, abs=0.005)
    assert held_out["min_iou"] == pytest.approx(0.854, abs=0.005)
    depth_only = masks["depth_only"]["held_out"]
    assert (depth_only["mean_iou"], depth_only["min_iou"]) == pytest.approx((0.869, 0.821),
                                                                             abs=0.005)  # fmt: skip
    tuned = masks["colour_and_depth"]["tuned_on"]
    assert (tuned["mean_iou"], tuned["min_iou"]) == pytest.approx((0.907, 0.772), abs=0.005)
    loo = masks["leave_one_out"]
    assert len(loo["frames"]) == 10 and loo["mean_iou"] == pytest.approx(0.899, abs=0.005)
    # what colour adds on frames never tuned on, and the targets met
    assert held_out["mean_iou"] > depth_only["mean_iou"] + 0.02
    assert held_out["mean_iou"] >= report["targets"]["mean_iou"] == 0.88
    assert held_out["min_iou"] >= report["targets"]["min_iou"] == 0.75


def test_a_port_in_use_is_refused_and_a_free_one_accepted():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(InvalidInputError) as refused:
            check_port_free("127.0.0.1", port)
        message = str(refused.value)
        assert f"127.0.0.1:{port}" in message and "--port" in message and "\n" not in message
    check_port_free("127.0.0.1", port)  # closed again: free
    for port in (1024, 65535):
        check_port(port)
    for port in (0, -1, 65536):
        with pytest.raises(InvalidInputError, match="--port must be within 1..65535"):
            check_port(port)


def test_serve_refuses_a_port_out_of_range_in_one_line(capsys):
    assert main(["serve", "--config", str(ROOT / "configs" / "sim.yaml"), "--port", "70000"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "pushbot: error: --port must be within 1..65535"
