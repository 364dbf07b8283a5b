"""The control panel shared by every tab: e-stop, status, session controls and the log."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import viser

from hardware.types import ToolPose
from pushbot.model.catalogue import TRIAL_PLANNERS
from pushbot.sessions.display import mechanics_text
from pushbot.sessions.operator import Operator, OperatorState, target_text
from pushbot.ui.server import TokenGate

if TYPE_CHECKING:
    from viser._gui_handles import GuiProgressBarHandle  # viser 1.1 does not export it

LOG_LINES = 12
T = TypeVar("T")


class Panel:
    """The panel's handles, wired to an `Operator`; what moves the robot needs the token."""

    def __init__(self, server: viser.ViserServer, operator: Operator, gate: TokenGate) -> None:
        self.operator, self.gate = operator, gate
        self.lines: list[str] = []
        self._log_lock = threading.Lock()
        gui = server.gui
        self.estop: viser.GuiButtonHandle = gui.add_button("EMERGENCY STOP", color="red", order=0)
        self.clear: viser.GuiButtonHandle = gui.add_button("Clear e-stop", color="gray", order=1)
        self.status: viser.GuiMarkdownHandle = gui.add_markdown("connecting…", order=2)
        #: how well the model predicted the pushes made (predicted vs measured), under the status
        self.prediction: viser.GuiMarkdownHandle = gui.add_markdown(
            "prediction: no predicted push yet", order=2.2)
        with gui.add_folder("Session", order=3):
            self.pushes: viser.GuiNumberHandle[int] = gui.add_number(
                "Prior pushes", operator.pushes, min=1, max=100, step=1
            )
            self.collect: viser.GuiButtonHandle = gui.add_button("Collect priors", color="blue")
            self.progress: GuiProgressBarHandle = gui.add_progress_bar(0.0)
            self.model: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Model", tuple(operator.checkpoints)
            )
            self.planner: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Planner", TRIAL_PLANNERS, initial_value=operator.planner
            )
            #: the target's heading dropped: any heading will do (turn its ring to set one)
            self.any_heading: viser.GuiButtonHandle = gui.add_button(
                "Target: any heading", color="gray"
            )
            self.plan: viser.GuiButtonHandle = gui.add_button("Plan", color="indigo")
            self.step: viser.GuiButtonHandle = gui.add_button("Step", color="green")
            self.run: viser.GuiButtonHandle = gui.add_button("Run", color="teal")
            self.pause: viser.GuiButtonHandle = gui.add_button("Pause", color="yellow")
            self.look: viser.GuiButtonHandle = gui.add_button("Look again", color="gray")
            self.uncertainty: viser.GuiCheckboxHandle = gui.add_checkbox(
                "Heatmap: uncertainty", False
            )

        with gui.add_folder("Log", order=4):
            self.log: viser.GuiMarkdownHandle = gui.add_markdown("")
        self._wire()

    def _wire(self) -> None:
        op = self.operator
        self.estop.on_click(lambda _: op.emergency_stop())  # no token: anyone may
        self._setting(
            self.pushes, "change the prior pushes", lambda v: setattr(op, "pushes", int(v))
        )
        self._setting(self.model, "change the model", lambda v: setattr(op, "model", v))
        self._setting(self.planner, "change the planner", lambda v: setattr(op, "planner", v))
        self._control(self.clear, "clear the e-stop", op.clear_emergency_stop)
        self._control(self.collect, "collect priors", self._collect)
        self._control(self.plan, "plan", op.plan)
        self._control(self.step, "step", op.step)
        self._control(self.run, "run", op.run)
        self._control(self.pause, "pause", op.pause)
        self._control(self.look, "look", op.look)

    def _setting(
        self, handle: viser.GuiInputHandle[T], what: str, apply: Callable[[T], object]
    ) -> None:
        """An input only token holders may change: anyone else's change is put back."""
        kept = [handle.value]

        @handle.on_update
        def _(event: viser.GuiEvent[Any]) -> None:
            if handle.value == kept[0]:
                return
            if event.client_id is not None and not self.permits(event.client_id, what):
                handle.value = kept[0]
                return
            kept[0] = handle.value
            apply(handle.value)

    def _control(
        self, button: viser.GuiButtonHandle, what: str, action: Callable[[], object]
    ) -> None:
        @button.on_click
        def _(event: viser.GuiEvent[viser.GuiButtonHandle]) -> None:
            if self.permits(event.client_id, what):
                action()

    def _collect(self) -> None:
        self.progress.value = 0.0
        self.operator.collect_priors()

    def permits(self, client_id: int | None, what: str) -> bool:
        """Whether the client may do `what`; a refusal goes to the log."""
        if client_id is not None and self.gate.allowed(client_id):
            return True
        self.say(f"refused to {what}: this page has no operator token (view only)")
        return False

    def say(self, text: str) -> None:
        """A timestamped line at the top of the log (the last `LOG_LINES` are kept)."""
        with self._log_lock:  # messages come from the worker, the poller and viser's callbacks
            self.lines = [*self.lines, f"`{time.strftime('%H:%M:%S')}` {text}"][-LOG_LINES:]
            self.log.content = "  \n".join(reversed(self.lines))

    def show_progress(self, done: int) -> None:
        """Prior pushes done, as a share of those asked for."""
        self.progress.value = min(100.0, 100.0 * done / self.operator.pushes)

    def refresh(self, pose: ToolPose) -> None:
        """The live status and which buttons may be pressed (viser sends only what changed)."""
        op = self.operator
        self.status.content = status_text(op, pose)
        waiting = op.state is not OperatorState.WAITING
        for button, disabled in ((self.collect, op.busy), (self.plan, op.busy),
                                 (self.step, waiting), (self.run, waiting)):  # fmt: skip
            button.disabled = disabled


def status_text(op: Operator, pose: ToolPose) -> str:
    """The status block: state, devices, tool, calibration, target and trial."""
    pusher, camera = op.rig.pusher, op.rig.camera
    p = pose.position
    lines = [
        f"**{'E-STOPPED' if pusher.estopped else op.state.value}**",
        f"camera: {'connected' if camera.is_connected else 'disconnected'} · "
        f"pusher: {'connected' if pusher.is_connected else 'disconnected'}",
        f"tool: ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m",
        f"calibration: {calibration(op)}",
    ]
    if op.target is not None:
        lines.append(f"target: {target_text(op.target)}" +
                     ("" if len(op.target) == 3 else ", any heading"))  # fmt: skip
    trial = op.trial
    if trial is not None:
        heading = trial.heading_error
        turn = "" if heading is None else f", heading error {math.degrees(heading):+.0f}°"
        lines.append(
            f"trial: {trial.steps} push{'' if trial.steps == 1 else 'es'}, "
            f"{trial.distance * 1000:.0f} mm to go{turn}" + (" · reached" if trial.success else "")
        )
        mechanics = trial.mechanics()
        if mechanics is not None:
            lines.append(f"identified: {mechanics_text(mechanics)}")
    return "  \n".join(lines)



def calibration(op: Operator) -> str:
    """Where the camera's pose comes from (a nominal mount in bold: it is a guess)."""
    return f"**{op.mount}**" if op.mount.startswith("NOMINAL") else op.mount
