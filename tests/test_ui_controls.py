"""The web UI's controls as pages use them: a real viser server over the simulated rig, and
websocket clients sending what viser's page sends (a click on a button, a changed input, a click
on the table, a dragged target), one with the operator token and one without. Pause stops at the
end of the push under way; a target off the workspace is refused; a view-only page can change no
setting. (tests/test_web_ui.py drives the same UI from a real browser.)"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec.msgpack
import numpy as np
import pytest
import viser
from session_processes import mid_push, records
from support import free_port, wait_for
from viser import _messages  # the wire format, only to stand in for the page here
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from pushbot.rig.build import build_rig
from pushbot.sessions.operator import Operator, OperatorState
from pushbot.ui.app import WebUI
from pushbot.ui.server import make_server, stop_server

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "t0ken-for-tests"
REFUSED = "this page has no operator token (view only)"


class Page:
    """A websocket client as viser's page makes one (its messages read and dropped)."""

    def __init__(self, server: viser.ViserServer, port: int, query: str) -> None:
        known = set(server.get_clients())
        self.ws = connect(f"ws://127.0.0.1:{port}/{query}",
                          subprotocols=[f"viser-v{viser.__version__}"])  # fmt: skip
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        self.send(_messages.ViewerCameraMessage(  # viser counts a client from its first camera
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 1.0), fov=1.0, near=0.01, far=100.0,
            image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0),
        ))  # fmt: skip
        wait_for(lambda: set(server.get_clients()) - known, 20, "the page to connect")
        (self.client_id,) = set(server.get_clients()) - known

    def _drain(self) -> None:
        try:
            for _ in self.ws:
                pass
        except ConnectionClosed:
            pass

    def send(self, message: Any) -> None:
        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def set(self, handle: Any, value: object) -> None:
        """Change an input (a number, a dropdown) as the page does."""
        self.send(_messages.GuiUpdateMessage(handle._impl.uuid, {"value": value}))

    def click(self, button: viser.GuiButtonHandle) -> None:
        self.send(_messages.GuiUpdateMessage(button._impl.uuid, {"value": True}))

    def click_table(self, x: float, y: float, z: float = 0.0) -> None:
        """A click on the scene whose ray meets the table at (x, y)."""
        self.send(_messages.ScenePointerMessage(
            event_type="click", ray_origin=(x, y, z + 0.5), ray_direction=(0.0, 0.0, -1.0),
            screen_pos=((0.5, 0.5),), modifier=None,
        ))  # fmt: skip

    def drag_target(self, handle: viser.TransformControlsHandle, x: float, y: float) -> None:
        """Drag the target marker to (x, y) and let go."""
        z = float(handle.position[2])
        self.send(_messages.TransformControlsDragStartMessage(handle.name))
        self.send(_messages.TransformControlsUpdateMessage(handle.name, (1.0, 0.0, 0.0, 0.0),
                                                           (x, y, z)))  # fmt: skip
        self.send(_messages.TransformControlsDragEndMessage(handle.name))

    def close(self) -> None:
        self.ws.close()


class Served:
    def __init__(self, rig: Any, operator: Operator, ui: WebUI, viewer: Page, holder: Page):
        self.rig, self.operator, self.ui = rig, operator, ui
        self.viewer, self.holder = viewer, holder

    def log(self) -> str:
        return "\n".join(self.ui.panel.lines)

    def wait_log(self, text: str, timeout: float = 30) -> None:
        wait_for(lambda: text in self.log(), timeout, repr(text), self.log)


@pytest.fixture
def served(tmp_path) -> Iterator[Served]:
    rig = build_rig(ROOT / "configs" / "sim.yaml")
    rig.connect()
    port = free_port()
    server = make_server("127.0.0.1", port)
    operator = Operator(rig, tmp_path / "serve", pushes=3,
                        checkpoints={"shipped": None, "physics": None})  # fmt: skip
    ui = WebUI(server, operator, token=TOKEN)
    operator.observer.observers.append(ui)
    viewer = Page(server, port, "")
    holder = Page(server, port, f"?token={TOKEN}")
    wait_for(lambda: ui.gate.allowed(holder.client_id), 20, "the token holder's authorisation")
    assert not ui.gate.allowed(viewer.client_id)
    try:
        yield Served(rig, operator, ui, viewer, holder)
    finally:
        viewer.close()
        holder.close()
        ui.close()
        operator.close()
        stop_server(server)
        rig.disconnect()


def test_a_view_only_page_changes_no_setting_and_the_operators_page_does(served):
    op, panel = served.operator, served.ui.panel
    changes = [(panel.pushes, "pushes", 5, "change the prior pushes"),
               (panel.model, "model", "physics", "change the model"),
               (panel.planner, "planner", "baseline", "change the planner")]  # fmt: skip
    before = {name: getattr(op, name) for _, name, _, _ in changes}
    assert before == {"pushes": 3, "model": "shipped", "planner": "auto"}
    for handle, name, value, what in changes:
        served.viewer.set(handle, value)
        served.wait_log(f"refused to {what}: {REFUSED}")
        wait_for(lambda h=handle, n=name: h.value == before[n], 10, f"the {name} put back")
        assert getattr(op, name) == before[name]
    # the same changes from the page with the token are taken
    for handle, name, value, _ in changes:
        served.holder.set(handle, value)
        wait_for(lambda n=name, v=value: getattr(op, n) == v, 10, f"the {name} changed")
        assert handle.value == value
    assert served.log().count("refused") == 3


def test_a_target_off_the_workspace_is_refused_and_one_on_it_taken(served):
    op, scene = served.operator, served.ui.scene
    served.holder.click_table(0.90, 0.0)  # beyond workspace_max x = 0.60
    served.wait_log("target (0.900, 0.000) is outside the workspace: unreachable")
    assert op.target is None and not scene.target.visible
    served.viewer.click_table(0.45, 0.10)  # on the workspace, but a page without the token
    served.wait_log(f"refused to set the target: {REFUSED}")
    assert op.target is None
    served.holder.click_table(0.45, 0.10)
    served.wait_log("target set to (0.450, 0.100) m")
    assert np.allclose(op.target, [0.45, 0.10])
    assert scene.target.visible and np.allclose(scene.target.position[:2], [0.45, 0.10])
    # dragging the marker off the workspace: refused, and the marker back on the target
    served.holder.drag_target(scene.target, 0.45, 0.40)  # beyond workspace_max y = 0.25
    served.wait_log("target (0.450, 0.400) is outside the workspace: unreachable")
    assert np.allclose(op.target, [0.45, 0.10])
    wait_for(lambda: np.allclose(scene.target.position[:2], [0.45, 0.10]), 10,
             "the marker back on the target", lambda: str(scene.target.position))  # fmt: skip


@pytest.mark.slow
def test_pause_ends_the_push_under_way_then_holds(served):
    op, panel, holder = served.operator, served.ui.panel, served.holder
    priors = op.root / "priors"
    holder.click(panel.collect)
    wait_for(mid_push(priors, "prior", 0), 120, "prior push 0 under way", served.log)
    served.viewer.click(panel.pause)  # no token: nothing pauses
    served.wait_log(f"refused to pause: {REFUSED}")
    wait_for(mid_push(priors, "prior", 1), 120, "prior push 1 under way", served.log)
    holder.click(panel.pause)
    wait_for(lambda: not op.busy, 120, "the collection to stop", served.log)
    done = [r for r in records(priors) if r["status"] == "done"]
    assert [r["index"] for r in done] == [0, 1] and not any(r.get("interrupted") for r in done)
    assert "2 prior pushes recorded" in served.log()
    holder.click(panel.collect)  # continues the session: the third push only
    served.wait_log("3 prior pushes recorded", 120)
    assert [r["index"] for r in records(priors) if r["status"] == "done"] == [0, 1, 2]

    # a trial: Run, then Pause in the middle of its first push
    x, y, _ = served.rig.scene.object_pose()
    assert op.set_target(np.array([x - 0.15, y]))  # far enough for several pushes
    holder.click(panel.plan)
    wait_for(lambda: op.state is OperatorState.WAITING, 120, "the first planned push", served.log)
    holder.click(panel.run)
    trial = op.root / "trial-1"
    wait_for(mid_push(trial, "plan", 0), 120, "trial push 0 under way", served.log)
    holder.click(panel.pause)
    wait_for(lambda: op.state is OperatorState.WAITING or not op.busy, 120, "the trial to hold")
    assert op.state is OperatorState.WAITING and op.trial is not None
    assert op.trial.steps == 1  # the push under way finished; no other started
    assert [r["status"] for r in records(trial) if r["kind"] == "plan"] == ["started", "done"]
    holder.click(panel.step)  # and it goes on one push at a time
    wait_for(lambda: op.trial.steps == 2 or not op.busy, 120, "one more push", served.log)
    wait_for(lambda: op.state is OperatorState.WAITING or not op.busy, 120, "the trial to hold")
    assert op.trial.steps == 2 and op.state is OperatorState.WAITING
