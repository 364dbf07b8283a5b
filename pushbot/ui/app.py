"""`pushbot serve`: the live operator UI in the browser (viser), composed of its parts.

The scene and the panel are shared by every tab (viser syncs `server.scene` / `server.gui` to all
clients). An operator token is needed for anything that moves the robot: the page must be
opened as `http://HOST:PORT/?websocket=ws://HOST:PORT/?token=TOKEN` (viser's own `websocket`
parameter carries the token to the server); viewing and the e-stop need none.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from pushbot.planning.trial import PlannedPush, Trial
from pushbot.sessions.display import PredictionTally, outline
from pushbot.sessions.observers import Look, Observer
from pushbot.sessions.operator import Operator, target_text
from pushbot.ui.camera import CameraView
from pushbot.ui.panel import Panel
from pushbot.ui.poller import Poller
from pushbot.ui.scene import Scene
from pushbot.ui.server import TokenGate

POLL_S = 0.25  # the live status's refresh period


class WebUI(Observer):
    """An `Operator`'s scene, panel and camera image on a viser server, told of its session,
    refreshed live."""

    def __init__(self, server: viser.ViserServer, operator: Operator, token: str) -> None:
        self.server, self.operator = server, operator
        self.gate = TokenGate(server, token)
        self.scene = Scene(server, operator.rig.config.safety)
        self.panel = Panel(server, operator, self.gate)
        self.camera = CameraView(server, order=2.5)  # below the status, above the session
        self.scene.on_pick(self._set_target, self._clicked, self._join_clicked)
        self._candidates: Any = None  # the table's objects last drawn
        #: the current session's or trial's predicted vs measured pushes
        self.tally, self._tally_kind = PredictionTally(), None
        uncertainty = self.panel.uncertainty
        uncertainty.on_update(lambda _: self.scene.show_uncertainty(bool(uncertainty.value)))
        self.panel.any_heading.on_click(lambda event: self._drop_heading(event.client_id))
        self._poller = Poller(self._refresh, POLL_S, name="pushbot-ui-poll")

    def _set_target(self, client_id: int | None, target: np.ndarray) -> None:
        """A target from a tab: (x, y), or (x, y, θ) with the heading (rad) its ring gave."""
        if not self.panel.permits(client_id, "set the target"):
            self.scene.place_target(self.operator.target)  # back where the operator has it
            return
        if self.operator.set_target(target):
            goal = self.operator.target
            self.scene.place_target(goal)
            self.camera.show_target(goal)
            self.on_message(f"target set to {target_text(goal)}")
        else:  # refused (off the workspace): a dragged marker goes back to the operator's target
            self.scene.place_target(self.operator.target)

    def _drop_heading(self, client_id: int | None) -> None:
        """The panel's "any heading": the target becomes its position only."""
        target = self.operator.target
        if target is None or len(target) < 3:
            self.on_message("the target has no heading to drop")
            return
        self._set_target(client_id, target[:2])

    def _keeping_heading(self, xy: np.ndarray) -> np.ndarray:
        """A clicked point as the target, with the heading the target has (if any)."""
        target = self.operator.target
        if target is None or len(target) < 3:
            return np.asarray(xy, dtype=float)[:2]
        return np.r_[np.asarray(xy, dtype=float)[:2], target[2]]

    def _clicked(self, client_id: int | None, xy: np.ndarray) -> None:
        """A click on an object the last look saw chooses it (when no job runs); elsewhere it
        sets the target."""
        operator = self.operator
        if operator.object_at(xy):
            if self.panel.permits(client_id, "choose the object") and operator.choose_object(xy):
                self.scene.forget_trial()  # another object: its footprint from its looks
            return  # (refused in the log while a job runs)
        self._set_target(client_id, self._keeping_heading(xy))

    def _join_clicked(self, client_id: int | None, xy: np.ndarray) -> None:
        """A Shift-click (or Ctrl-click) on a piece joins it to the object being pushed (one
        object that perception saw in pieces); elsewhere it is a plain click."""
        if not self.operator.object_at(xy):
            self._clicked(client_id, xy)
            return
        if not self.panel.permits(client_id, "join a piece to the object"):
            return
        if self.operator.join_object(xy):  # (refused in the log while a job runs)
            self.scene.forget_trial()  # a bigger object: its footprint from its looks

    def _show_candidates(self) -> None:
        """The objects of the latest look other than the pushed one (all of them when none
        could be chosen: the camera image then shows them to click)."""
        table = self.operator.table
        seen = table.candidates
        if seen is None or seen is self._candidates:
            return
        frame = table.candidates_frame
        others = [o for o in seen.objects if o is not seen.chosen]
        z = self.scene.table_z
        self.scene.show_others([outline(o.mask_topdown, o.centre, z) for o in others])
        if seen.chosen is None and frame is not None:  # none chosen: all of them, to click
            k = frame.intrinsics
            self.camera.show_candidates({
                "colour": frame.colour, "others_image": seen.union_image(),
                "K": np.array([k.fx, k.fy, k.cx, k.cy]), "T_base_camera": frame.T_base_camera,
                "T_world_table": seen.T_world_table,
            })  # fmt: skip
        self._candidates = seen  # drawn

    def _refresh(self) -> None:
        self._show_candidates()
        pose = self.operator.rig.pusher.tool_pose()
        self.panel.refresh(pose)
        self.scene.tool.position = tuple(round(float(v), 4) for v in pose.position)

    # ---- the session's observer -------------------------------------------------------------
    def on_look(self, step: int, look: Look) -> None:
        self.scene.show_look(look)
        self.camera.show_look(look)

    def on_prior(self, record: dict[str, Any]) -> None:
        self.panel.show_progress(record["index"] + 1)

    def on_map(self, trial: Trial) -> None:
        self.tally, self._tally_kind = PredictionTally(), "plan"  # a new trial: its own tally
        self.panel.prediction.content = self.tally.text()
        self.scene.show_trial(trial)  # (again for a new target: the ghosts were toward the old)
        self.camera.show_target(trial.target)

    def on_plan(self, step: int, trial: Trial, planned: PlannedPush) -> None:
        self.scene.show_plan(trial, planned)
        self.camera.show_push(planned.start, planned.end, trial.target)

    def on_push(self, record: dict[str, Any], trial: Trial | None) -> None:
        self.scene.add_push(record)
        if record.get("kind") != self._tally_kind:  # priors, then a trial: each its own tally
            self.tally, self._tally_kind = PredictionTally(), record.get("kind")
        if self.tally.add(record) is not None:
            what = "trial" if record.get("kind") == "plan" else "priors (from those before)"
            self.panel.prediction.content = f"{what}: {self.tally.text()}"

    def on_message(self, text: str) -> None:
        self.panel.say(text)

    def close(self) -> None:
        self._poller.close()
