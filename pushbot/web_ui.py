"""`pushbot serve`: the live operator UI in the browser (viser).

The scene and the panel are shared by every tab (viser syncs `server.scene` / `server.gui` to all
clients). Off 127.0.0.1 an operator token is needed for anything that moves the robot: the page
must be opened as `http://HOST:PORT/?websocket=ws://HOST:PORT/?token=TOKEN` (viser's own
`websocket` parameter carries the token to the server); viewing and the e-stop need none.
"""

from __future__ import annotations

import secrets
import socket
import threading
import time
import urllib.parse
from typing import Any

import numpy as np

from pushbot.operator import Operator
from pushbot.planning_trial import PlannedPush, Trial
from pushbot.scene_geometry import colours, map_geometry, outline
from pushbot.sessions import Look, Observer

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
LOG_LINES = 12


def operator_url(host: str, port: int, token: str | None) -> str:
    """The address to open (with the token for operators where one is needed)."""
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else host  # reachable by name
    base = f"http://{shown}:{port}/"
    if not token:
        return base
    inner = urllib.parse.quote(f"ws://{shown}:{port}/?token={token}", safe="")
    return f"{base}?websocket={inner}"


def _client_token(server: Any, client_id: int) -> str | None:
    """The token in the client's websocket URL (viser keeps the handshake on its connection)."""
    connections = getattr(getattr(server, "_websock_server", None), "_live_connections", {})
    connection = connections.get(client_id)
    request = getattr(connection, "request", None)
    if request is None:
        return None
    query = urllib.parse.urlsplit(request.path).query
    return (urllib.parse.parse_qs(query).get("token") or [None])[0]


class WebUI(Observer):
    """The viser scene and panel over an `Operator`."""

    def __init__(self, server: Any, operator: Operator, token: str | None = None) -> None:
        self.server, self.operator, self.token = server, operator, token
        self.authorised: set[int] = set()
        self.lines: list[str] = []
        self._log_lock = threading.Lock()
        self._shown: dict[tuple[int, str], Any] = {}
        self.show_uncertainty = False
        self._last_plan: tuple[Trial, PlannedPush] | None = None
        self._history: list[np.ndarray] = []
        self._stop = threading.Event()
        self.table_z = operator.rig.config.safety.table_z
        self._scene()
        self._panel()

        @server.on_client_connect
        def _(client: Any) -> None:
            if self.token is None or (
                (given := _client_token(server, client.client_id))
                and secrets.compare_digest(given, self.token)
            ):
                self.authorised.add(client.client_id)

        self._poller = threading.Thread(target=self._poll, name="pushbot-ui-poll", daemon=True)
        self._poller.start()

    # ---- scene ------------------------------------------------------------------------------
    def _scene(self) -> None:
        scene, limits = self.server.scene, self.operator.rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        camera = self.server.initial_camera
        camera.position = (cx - 0.12, cy - 0.42, self.table_z + 0.42)
        camera.look_at = (cx, cy, self.table_z)
        camera.up = (0.0, 0.0, 1.0)
        scene.add_box(
            "/table",
            color=(205, 190, 160),
            dimensions=(x1 - x0 + 0.1, y1 - y0 + 0.1, 0.01),
            position=(cx, cy, self.table_z - 0.005),
        )
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        edges = np.stack([corners[:-1], corners[1:]], axis=1)
        scene.add_line_segments(
            "/workspace",
            np.c_[edges.reshape(-1, 2), np.full(8, self.table_z + 0.001)].reshape(-1, 2, 3),
            colors=(90, 90, 90),
            thickness=0.002,
        )
        self.points = scene.add_point_cloud(
            "/points", np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), point_size=0.002
        )
        self.outline = scene.add_line_segments(
            "/object/outline", np.zeros((1, 2, 3)), colors=(255, 140, 0), thickness=0.004
        )
        self.object_frame = scene.add_frame("/object/pose", axes_length=0.05, axes_radius=0.003)
        self.tool = scene.add_frame("/pusher", axes_length=0.06, axes_radius=0.004)
        self.target = scene.add_transform_controls(
            "/target",
            scale=0.12,
            position=(cx, cy, self.table_z + 0.004),
            disable_rotations=True,
            active_axes=(True, True, False),
            visible=False,
        )
        self.target_marker = scene.add_icosphere(
            "/target/marker", radius=0.012, color=(230, 30, 30)
        )
        self.heatmap = scene.add_point_cloud(
            "/heatmap", np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), point_size=0.006
        )
        self.efficient = scene.add_arrows(
            "/actions/efficient",
            np.zeros((1, 2, 3)),
            colors=(60, 160, 255),
            shaft_radius=0.0008,
            head_radius=0.002,
            head_length=0.005,
        )
        self.next_push = scene.add_arrows(
            "/actions/next",
            np.zeros((1, 2, 3)),
            colors=(255, 0, 0),
            shaft_radius=0.002,
            head_radius=0.005,
            head_length=0.01,
        )
        self.executed = scene.add_line_segments(
            "/history/measured", np.zeros((1, 2, 3)), colors=(0, 190, 0), thickness=0.003
        )
        self.predicted = scene.add_line_segments(
            "/history/predicted", np.zeros((1, 2, 3)), colors=(255, 160, 0), thickness=0.003
        )
        self._predicted: list[np.ndarray] = []

        @self.target.on_update
        def _(event: Any) -> None:
            if event.phase == "end" or event.phase is None:
                x, y, _ = event.target.position
                self._set_target(event.client_id, np.array([x, y]))

        @scene.on_click()
        def _(event: Any) -> None:
            o, d = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
            if abs(d[2]) < 1e-9:
                return
            hit = o + d * ((self.table_z - o[2]) / d[2])
            self._set_target(event.client_id, hit[:2])

    def _set_target(self, client_id: int, xy: np.ndarray) -> None:
        if not self._allowed(client_id, "set the target"):
            current = self.operator.target  # put the marker back where the operator has it
            if current is not None:
                self.target.position = (float(current[0]), float(current[1]), self.table_z + 0.004)
            self.target.visible = current is not None
            return
        if self.operator.set_target(xy):
            self.target.position = (float(xy[0]), float(xy[1]), self.table_z + 0.004)
            self.target.visible = True
            self.on_message(f"target set to ({xy[0]:.3f}, {xy[1]:.3f}) m")

    # ---- panel ------------------------------------------------------------------------------
    def _panel(self) -> None:
        gui = self.server.gui
        self.estop = gui.add_button("EMERGENCY STOP", color="red", order=0)
        self.clear = gui.add_button("Clear e-stop", color="gray", order=1)
        self.status = gui.add_markdown("connecting…", order=2)
        with gui.add_folder("Session", order=3):
            self.pushes = gui.add_number(
                "Prior pushes", self.operator.pushes, min=1, max=100, step=1
            )
            self.collect = gui.add_button("Collect priors", color="blue")
            self.progress = gui.add_progress_bar(0.0)
            self.model = gui.add_dropdown("Model", tuple(self.operator.checkpoints))
            self.planner = gui.add_dropdown("Planner", ("proposed", "baseline"))
            self.plan = gui.add_button("Plan", color="indigo")
            self.step = gui.add_button("Step", color="green")
            self.run = gui.add_button("Run", color="teal")
            self.pause = gui.add_button("Pause", color="yellow")
            self.look = gui.add_button("Look again", color="gray")
            self.uncertainty = gui.add_checkbox("Heatmap: uncertainty", False)
        with gui.add_folder("Log", order=4):
            self.log = gui.add_markdown("")

        self.estop.on_click(lambda _: self.operator.emergency_stop())  # no token: anyone may
        self._setting(
            self.pushes,
            "change the prior pushes",
            lambda v: setattr(self.operator, "pushes", int(v)),
        )
        self._setting(self.model, "change the model", lambda v: setattr(self.operator, "model", v))
        self._setting(self.planner, "change the planner",
                      lambda v: setattr(self.operator, "planner", v))  # fmt: skip
        self._control(self.clear, "clear the e-stop", self.operator.clear_emergency_stop)
        self._control(self.collect, "collect priors", self._collect)
        self._control(self.plan, "plan", self._plan)
        self._control(self.step, "step", self.operator.step)
        self._control(self.run, "run", self.operator.run)
        self._control(self.pause, "pause", self.operator.pause)
        self._control(self.look, "look", self.operator.look)

        @self.uncertainty.on_update
        def _(_: Any) -> None:
            self.show_uncertainty = bool(self.uncertainty.value)
            if self._last_plan is not None:
                self._draw_plan(*self._last_plan)

    def _setting(self, handle: Any, what: str, apply: Any) -> None:
        """An input only token holders may change: anyone else's change is put back."""
        kept = [handle.value]

        @handle.on_update
        def _(event: Any) -> None:
            if handle.value == kept[0]:
                return
            if event.client_id is not None and not self._allowed(event.client_id, what):
                handle.value = kept[0]
                return
            kept[0] = handle.value
            apply(handle.value)

    def _control(self, button: Any, what: str, action: Any) -> None:
        @button.on_click
        def _(event: Any) -> None:
            if self._allowed(event.client_id, what):
                action()

    def _allowed(self, client_id: int, what: str) -> bool:
        if client_id in self.authorised:
            return True
        self.on_message(f"refused to {what}: this page has no operator token (view only)")
        return False

    def _collect(self) -> None:
        self.progress.value = 0.0
        self.operator.collect_priors()

    def _plan(self) -> None:
        self.operator.plan()

    # ---- observer ---------------------------------------------------------------------------
    def on_look(self, step: int, look: Look) -> None:
        a = look.arrays
        if a.get("points") is not None and len(a["points"]):
            self.points.points = a["points"].astype(np.float32)
            self.points.colors = np.asarray(a["point_colours"], np.uint8)
        ring = outline(look.view.mask, look.view.centre, self.table_z)
        self.outline.points = np.stack([ring[:-1], ring[1:]], axis=1)
        x, y, th = (float(v) for v in look.view.pose)
        self.object_frame.position = (x, y, self.table_z + 0.003)
        self.object_frame.wxyz = (np.cos(th / 2), 0.0, 0.0, np.sin(th / 2))

    def on_prior(self, record: dict[str, Any]) -> None:
        self.progress.value = min(100.0, 100.0 * (record["index"] + 1) / self.operator.pushes)

    def on_map(self, trial: Trial) -> None:
        self.target.position = (*trial.target, self.table_z + 0.004)
        self.target.visible = True

    def on_plan(self, step: int, trial: Trial, planned: PlannedPush) -> None:
        self._last_plan = (trial, planned)
        self._draw_plan(trial, planned)

    def _draw_plan(self, trial: Trial, planned: PlannedPush) -> None:
        g = map_geometry(trial.amap, trial.pose, self.table_z)
        values = g.std if self.show_uncertainty else trial.last_costs
        self.heatmap.points = g.contacts.astype(np.float32)
        self.heatmap.colors = colours(values, reverse=True)  # bright = best / most certain
        eff = trial.amap.efficient
        self.efficient.points = np.stack([g.starts[eff], g.ends[eff]], axis=1)
        z = self.table_z + 0.006
        self.next_push.points = np.array([[[*planned.start, z], [*planned.end, z]]])

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None:
        before = np.asarray(record["before_pose"], float)
        after = np.asarray(record["after_pose"], float)
        z = self.table_z + 0.008
        self._history.append(np.array([[*before[:2], z], [*after[:2], z]]))
        self.executed.points = np.array(self._history)
        if "predicted" in record:
            guess = before[:2] + np.asarray(record["predicted"][:2])
            self._predicted.append(np.array([[*before[:2], z], [*guess, z]]))
            self.predicted.points = np.array(self._predicted)

    def on_message(self, text: str) -> None:
        with self._log_lock:  # messages come from the worker, the poller and viser's callbacks
            self.lines = [*self.lines, f"`{time.strftime('%H:%M:%S')}` {text}"][-LOG_LINES:]
            self.log.content = "  \n".join(reversed(self.lines))

    # ---- live status ------------------------------------------------------------------------
    def _poll(self) -> None:
        while not self._stop.wait(0.25):
            try:
                self._refresh()
            except Exception:  # a device busy or gone for a moment: try again next tick
                continue

    def _refresh(self) -> None:
        op, rig = self.operator, self.operator.rig
        pusher, camera = rig.pusher, rig.camera
        pose = pusher.tool_pose()
        estop = pusher.estopped
        trial = op.trial
        lines = [
            f"**{'E-STOPPED' if estop else op.state}**",
            f"camera: {'connected' if camera.is_connected else 'disconnected'} · "
            f"pusher: {'connected' if pusher.is_connected else 'disconnected'}",
            f"tool: ({pose.position[0]:.3f}, {pose.position[1]:.3f}, {pose.position[2]:.3f}) m",
            f"calibration: {self.calibration}",
        ]
        if op.target is not None:
            lines.append(f"target: ({op.target[0]:.3f}, {op.target[1]:.3f}) m")
        if trial is not None:
            lines.append(
                f"trial: {trial.steps} push{'' if trial.steps == 1 else 'es'}, "
                f"{trial.distance * 1000:.0f} mm to go" + (" · reached" if trial.success else "")
            )
        waiting = op.state != "waiting for step / run"
        self._show(self.status, "content", "  \n".join(lines))
        self._show(self.tool, "position", tuple(round(float(v), 4) for v in pose.position))
        for button, disabled in ((self.collect, op.busy), (self.plan, op.busy),
                                 (self.step, waiting), (self.run, waiting)):  # fmt: skip
            self._show(button, "disabled", disabled)

    def _show(self, handle: Any, name: str, value: Any) -> None:
        """Assign only what changed: every assignment is a message to every browser tab."""
        key = (id(handle), name)
        if self._shown.get(key) != value:
            self._shown[key] = value
            setattr(handle, name, value)

    @property
    def calibration(self) -> str:
        camera = self.operator.rig.config.camera
        if camera.handeye:
            return f"hand-eye from {camera.handeye}"
        return "camera mount from the config (not calibrated)"

    def close(self) -> None:
        self._stop.set()
        self._poller.join(2)


def stop_server(server: Any) -> None:
    """Stop a viser server without its "Server stopped" line (the recording's path is last)."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def make_server(host: str, port: int) -> Any:
    """A viser server on host:port, without viser's own banner (pushbot prints the address)."""
    import contextlib
    import io

    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)
