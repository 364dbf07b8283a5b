"""The 3D scene shared by every tab: the table, what the camera saw, the map, the pushes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from hardware.safety import SafetyLimits
from pushbot.planning.trial import PlannedPush, Trial
from pushbot.sessions.display import colours, map_geometry, outline
from pushbot.sessions.observers import Look
from pushbot.ui.camera import OTHERS_RGB

TARGET_LIFT_M = 0.004  # heights above the table, so nothing flickers into its surface
NEXT_LIFT_M = 0.006
HISTORY_LIFT_M = 0.008


class Scene:
    """The scene's handles, made once and updated by assigning to them."""

    def __init__(self, server: viser.ViserServer, limits: SafetyLimits) -> None:
        scene, z = server.scene, limits.table_z
        self.table_z = z
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        camera = server.initial_camera  # viser's default shows the table as a speck
        camera.position = (cx - 0.12, cy - 0.42, z + 0.42)
        camera.look_at = (cx, cy, z)
        camera.up = (0.0, 0.0, 1.0)
        self.table: viser.BoxHandle = scene.add_box(
            "/table",
            color=(205, 190, 160),
            dimensions=(x1 - x0 + 0.1, y1 - y0 + 0.1, 0.01),
            position=(cx, cy, z - 0.005),
        )
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
        edges = np.stack([corners[:-1], corners[1:]], axis=1).reshape(-1, 2)
        self.workspace: viser.LineSegmentsHandle = scene.add_line_segments(
            "/workspace",
            np.c_[edges, np.full(8, z + 0.001)].reshape(-1, 2, 3),
            colors=(90, 90, 90),
            thickness=0.002,
        )
        self.points: viser.PointCloudHandle = scene.add_point_cloud(
            "/points", np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), point_size=0.002
        )
        self.outline: viser.LineSegmentsHandle = scene.add_line_segments(
            "/object/outline", np.zeros((1, 2, 3)), colors=(255, 140, 0), thickness=0.004
        )
        #: The other objects on the table (obstacles; with none chosen, the ones to click).
        self.others: viser.LineSegmentsHandle = scene.add_line_segments(
            "/others/outlines", np.zeros((1, 2, 3)), colors=OTHERS_RGB, thickness=0.003,
            visible=False,
        )  # fmt: skip
        self.object_frame: viser.FrameHandle = scene.add_frame(
            "/object/pose", axes_length=0.05, axes_radius=0.003
        )
        self.tool: viser.FrameHandle = scene.add_frame(
            "/pusher", axes_length=0.06, axes_radius=0.004
        )
        self.target: viser.TransformControlsHandle = scene.add_transform_controls(
            "/target",
            scale=0.12,
            position=(cx, cy, z + TARGET_LIFT_M),
            disable_rotations=True,
            active_axes=(True, True, False),
            visible=False,
        )
        self.target_marker: viser.IcosphereHandle = scene.add_icosphere(
            "/target/marker", radius=0.012, color=(230, 30, 30)
        )
        self.heatmap: viser.PointCloudHandle = scene.add_point_cloud(
            "/heatmap", np.zeros((1, 3), np.float32), np.zeros((1, 3), np.uint8), point_size=0.006
        )
        self.efficient: viser.ArrowsHandle = scene.add_arrows(
            "/actions/efficient", np.zeros((1, 2, 3)), colors=(60, 160, 255),
            shaft_radius=0.0008, head_radius=0.002, head_length=0.005,
        )  # fmt: skip
        self.next_push: viser.ArrowsHandle = scene.add_arrows(
            "/actions/next", np.zeros((1, 2, 3)), colors=(255, 0, 0),
            shaft_radius=0.002, head_radius=0.005, head_length=0.01,
        )  # fmt: skip
        # each push made: the measured motion (green) and, for a planned one, the predicted
        # (orange), as arrows from where the object was
        self.executed: viser.ArrowsHandle = scene.add_arrows(
            "/history/measured", np.zeros((1, 2, 3)), colors=(0, 190, 0),
            shaft_radius=0.0012, head_radius=0.003, head_length=0.006,
        )  # fmt: skip
        self.predicted: viser.ArrowsHandle = scene.add_arrows(
            "/history/predicted", np.zeros((1, 2, 3)), colors=(255, 160, 0),
            shaft_radius=0.0012, head_radius=0.003, head_length=0.006,
        )  # fmt: skip
        self.pressure_centre: viser.IcosphereHandle = scene.add_icosphere(
            "/object/pressure_centre", radius=0.006, color=(160, 0, 200), visible=False
        )
        self._top_z = self.table_z
        self._executed: list[np.ndarray] = []
        self._predicted: list[np.ndarray] = []
        self._plan: tuple[Trial, PlannedPush] | None = None
        self.uncertainty = False  # the heatmap shows cost (False) or uncertainty (True)
        self._scene = scene

    def on_pick(
        self,
        pick: Callable[[int, np.ndarray], None],
        click: Callable[[int, np.ndarray], None] | None = None,
        join: Callable[[int, np.ndarray], None] | None = None,
    ) -> None:
        """Call `pick(client_id, xy)` when a tab drops the target, `click(client_id, xy)`
        (default: `pick`) when it clicks the table, and `join(client_id, xy)` (default:
        `click`) when it clicks with Shift (or Ctrl / Cmd) held."""
        clicked = click or pick
        joined = join or clicked

        @self.target.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.phase == "end" or event.phase is None:
                x, y, _ = event.target.position
                pick(event.client_id, np.array([x, y]))

        def table_point(event: viser.SceneClickEvent) -> np.ndarray | None:
            o, d = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
            if abs(d[2]) < 1e-9:
                return None
            hit = o + d * ((self.table_z - o[2]) / d[2])  # where the ray meets the table
            return hit[:2]

        # viser calls each callback only for the modifiers it was registered with
        for modifier, call in ((None, clicked), ("shift", joined), ("cmd/ctrl", joined)):

            @self._scene.on_click(modifier=modifier)
            def _(event: viser.SceneClickEvent, call: Callable = call) -> None:
                xy = table_point(event)
                if xy is not None:
                    call(event.client_id, xy)

    def show_others(self, rings: list[np.ndarray]) -> None:
        """The other objects' outlines ((N+1, 3) closed rings); none hides them."""
        if rings:
            self.others.points = np.concatenate([np.stack([r[:-1], r[1:]], axis=1)
                                                 for r in rings])  # fmt: skip
        self.others.visible = bool(rings)

    def place_target(self, xy: np.ndarray | tuple[float, float] | None) -> None:
        """The target marker at xy (hidden for None)."""
        if xy is not None:
            self.target.position = (float(xy[0]), float(xy[1]), self.table_z + TARGET_LIFT_M)
        self.target.visible = xy is not None

    def show_look(self, look: Look) -> None:
        """The camera's points, the object's outline and its pose frame."""
        a = look.arrays
        if a.get("points") is not None and len(a["points"]):
            self.points.points = a["points"].astype(np.float32)
            self._top_z = float(np.max(a["points"][:, 2]))  # the object's top, for markers
            self.points.colors = np.asarray(a["point_colours"], np.uint8)
        ring = outline(look.view.mask, look.view.centre, self.table_z)
        self.outline.points = np.stack([ring[:-1], ring[1:]], axis=1)
        x, y, th = (float(v) for v in look.view.pose)
        self.object_frame.position = (x, y, self.table_z + 0.003)
        self.object_frame.wxyz = (np.cos(th / 2), 0.0, 0.0, np.sin(th / 2))

    def show_plan(self, trial: Trial, planned: PlannedPush) -> None:
        """The affordance heatmap, the efficient actions and the next push."""
        self._plan = (trial, planned)
        g = map_geometry(trial.amap, trial.pose, self.table_z)
        values = g.std if self.uncertainty else trial.last_costs
        self.heatmap.points = g.contacts.astype(np.float32)
        self.heatmap.colors = colours(values, reverse=True)  # bright = best / most certain
        eff = trial.amap.efficient
        self.efficient.points = np.stack([g.starts[eff], g.ends[eff]], axis=1)
        z = self.table_z + NEXT_LIFT_M
        self.next_push.points = np.array([[[*planned.start, z], [*planned.end, z]]])
        mechanics = trial.mechanics()
        if mechanics is not None:  # the identified pressure centre, a marker on the object
            x, y = mechanics["pressure_centre_m"]
            lift = max(self._top_z, self.table_z + NEXT_LIFT_M) + 0.004  # on top of the object
            self.pressure_centre.position = (x, y, lift)
        self.pressure_centre.visible = mechanics is not None

    def show_uncertainty(self, on: bool) -> None:
        """Colour the heatmap by uncertainty (or by cost), redrawing the last plan."""
        self.uncertainty = on
        if self._plan is not None:
            self.show_plan(*self._plan)

    def add_push(self, record: dict[str, Any]) -> None:
        """One more measured push (and its prediction, where the record has one)."""
        before = np.asarray(record["before_pose"], float)
        after = np.asarray(record["after_pose"], float)
        z = self.table_z + HISTORY_LIFT_M
        self._executed.append(np.array([[*before[:2], z], [*after[:2], z]]))
        self.executed.points = np.array(self._executed)
        if "predicted" in record:
            guess = before[:2] + np.asarray(record["predicted"][:2])
            self._predicted.append(np.array([[*before[:2], z], [*guess, z]]))
            self.predicted.points = np.array(self._predicted)
