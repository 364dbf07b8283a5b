"""The operator UI in a real browser (Debian's headless Chromium, driven by Playwright) on the
simulated rig: the page loads and renders, controls act on the stand-in, the e-stop halts it,
a page without the operator token may watch and e-stop but not move the robot, and every tab
sees the same state."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from support import free_port, open_page, wait_for

from hardware.errors import EmergencyStopError
from hardware.types import ToolPose
from pushbot.rig.build import build_rig
from pushbot.sessions.operator import Operator, OperatorState
from pushbot.ui.app import WebUI
from pushbot.ui.server import make_server, operator_url

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "t0ken-for-tests"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    rig = build_rig(ROOT / "configs" / "sim.yaml")
    rig.connect()
    port = free_port()
    server = make_server("127.0.0.1", port)
    operator = Operator(rig, tmp_path_factory.mktemp("serve"), pushes=3)
    ui = WebUI(server, operator, token=TOKEN)
    operator.observer.observers.append(ui)
    yield rig, operator, ui, port
    ui.close()
    operator.close()
    server.stop()
    rig.disconnect()


def click(page, name: str) -> None:
    page.get_by_role("button", name=name).click()


def log_text(ui: WebUI) -> str:
    return "\n".join(ui.panel.lines)


def test_the_operator_ui_drives_the_stand_in_from_the_browser(served, browser, tmp_path):
    rig, operator, ui, port = served
    start = rig.scene.object_pose()

    # a page without the token: it watches and may e-stop, but moves nothing
    viewer = open_page(browser, f"http://127.0.0.1:{port}/")
    # each wait on a browser round trip is generous: a software-rendered page on 2 busy cores
    # has shown the log 3-7 s behind the server when idle and over 10 s in a CI run
    for control in ("Collect priors", "Plan", "Look again", "Clear e-stop"):
        click(viewer, control)
        wait_for(lambda: "no operator token" in log_text(ui), 60, "the refusal")
        ui.panel.lines.clear()
    # a job would have been started (busy) before the refusal was logged: none was
    assert not operator.busy and np.allclose(rig.scene.object_pose(), start, atol=1e-6)
    click(viewer, "EMERGENCY STOP")
    wait_for(lambda: rig.pusher.estopped, 60, "the e-stop latch")

    # the operator's page (token in the URL)
    page = open_page(browser, operator_url("127.0.0.1", port, TOKEN))
    click(page, "Clear e-stop")
    wait_for(lambda: not rig.pusher.estopped, 60, "the e-stop to clear")
    click(page, "Collect priors")
    wait_for(
        lambda: "3 prior pushes recorded" in log_text(ui),
        120,
        "three prior pushes",
        lambda: log_text(ui),
    )
    moved = rig.scene.object_pose()
    assert np.linalg.norm(moved[:2] - start[:2]) > 0.003  # the stand-in's object was pushed
    # the page shows it too; 3-7 s behind the server here when idle, over 10 s in a busy CI run
    page.get_by_text("3 prior pushes recorded").first.wait_for()  # the page default, 120 s

    # a click on the table sets the target where the ray meets it
    box = page.locator("canvas").first.bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.45, box["y"] + box["height"] * 0.45)
    wait_for(lambda: operator.target is not None, 60, "a target from the click")
    operator.set_target(np.array([moved[0] + 0.06, moved[1]]))  # a short, sure trial
    click(page, "Plan")
    wait_for(lambda: operator.state is OperatorState.WAITING, 60, "the first planned push")
    assert ui.scene.next_push.points.shape == (1, 2, 3) and len(ui.scene.heatmap.points) == 500
    click(page, "Step")
    wait_for(lambda: operator.trial is not None and operator.trial.steps == 1, 60, "one push")
    wait_for(lambda: operator.state is OperatorState.WAITING, 60, "the next planned push")
    assert operator.trial.steps == 1  # one step is one push, then it waits again

    page.wait_for_timeout(1500)
    shot = tmp_path / "ui.png"
    page.screenshot(path=str(shot))
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert pixels.shape[:2] == (900, 1400) and pixels.std() > 10  # a rendered scene and panel

    # a second tab shows the same live state
    other = open_page(browser, f"http://127.0.0.1:{port}/")
    other.get_by_text("3 prior pushes recorded").first.wait_for()

    # a farther target (taken between pushes), run, and an e-stop in the middle of a push
    operator.set_target(np.array([moved[0] - 0.16, moved[1]]))
    click(page, "Run")
    trial_file = operator.root / "trial-1" / "pushes.jsonl"

    def under_way() -> bool:  # a push started and not yet done: the arm is moving
        last = json.loads(trial_file.read_text().splitlines()[-1])
        return last["kind"] == "plan" and last["status"] == "started" and last["index"] >= 2

    # The browser's e-stop latched the arm above; here the halt in the middle of a push is
    # checked from the server side: headless Chromium rendering in software on this machine's
    # 2 cores takes seconds to deliver a click while the simulation runs, so a browser click
    # cannot be timed to land inside one push.
    wait_for(under_way, 60, "a push under way")
    operator.emergency_stop()
    wait_for(lambda: not operator.busy, 30, "the trial to stop")
    assert rig.pusher.estopped
    held = np.asarray(rig.pusher.tool_pose().position)
    with pytest.raises(EmergencyStopError):  # latched: nothing moves it until cleared
        rig.pusher.move_to(ToolPose.pointing_down(held[0], held[1] + 0.05, held[2]), 0.05)
    assert np.allclose(np.asarray(rig.pusher.tool_pose().position), held, atol=1e-4)
    assert "EMERGENCY STOP" in log_text(ui)
    # the record is consistent: the push under way ends in a fault record, never left open
    trial_log = [json.loads(line) for line in trial_file.read_text().splitlines()]
    pushes = [r for r in trial_log if r["kind"] == "plan"]
    started = {r["index"] for r in pushes if r["status"] == "started"}
    ended = {r["index"] for r in pushes if r["status"] in ("done", "fault")}
    assert started == ended
    assert any(r["status"] == "fault" and "emergency" in r["error"].lower() for r in pushes), (
        pushes[-2:]
    )
    assert sum(r["kind"] == "target" for r in trial_log) == 2  # the new target, recorded
