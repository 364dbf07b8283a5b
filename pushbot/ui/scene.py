"""The 3D scene shared by every tab: the table, what the camera saw, the map, the pushes."""

from __future__ import annotations

import math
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
GHOST_LIFT_M = 0.005
NEXT_LIFT_M = 0.006
HISTORY_LIFT_M = 0.008
TARGET_RGB = (230, 30, 30)  # a pose target's footprint
ANY_HEADING_RGB = (240, 170, 170)  # a position target's: at the object's heading, faded
GHOST_RGB = (255, 175, 70)  # the planned sequence's footprints: the object's orange, lighter
#: A dragged target whose ring turned more than this (from where the scene put it) is a pose.
ROTATED_RAD = math.radians(0.5)


def yaw_quaternion(theta: float) -> tuple[float, float, float, float]:
    """wxyz of a turn by `theta` (rad) about the table's z."""
    return (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))


def quaternion_yaw(wxyz: Any) -> float:
    """The turn about z (rad, in [-π, π]) of a rotation wxyz (a turn about z only, here)."""
    w, x, y, z = (float(v) for v in wxyz)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def ring_segments(ring: np.ndarray, z: float) -> np.ndarray:
    """(K, 2, 3) the segments of a closed outline (K, 2 points, not repeated) at height z."""
    ring = np.c_[np.asarray(ring, float).reshape(-1, 2), np.full(len(ring), z)]
    return np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)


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
        # dragged on the table (x, y) and turned by its ring about z: the only rotator drei's
        # pivot controls show with the x and y axes active and z not
        self.target: viser.TransformControlsHandle = scene.add_transform_controls(
            "/target",
            scale=0.12,
            position=(cx, cy, z + TARGET_LIFT_M),
            disable_rotations=False,
            active_axes=(True, True, False),
            visible=False,
        )
        self.target_marker: viser.IcosphereHandle = scene.add_icosphere(
            "/target/marker", radius=0.012, color=TARGET_RGB
        )
        #: The object's footprint at the target, in the target's frame (it turns with the ring).
        self.target_outline: viser.LineSegmentsHandle = scene.add_line_segments(
            "/target/outline", np.zeros((1, 2, 3)), colors=TARGET_RGB, thickness=0.003,
            visible=False,
        )  # fmt: skip
        #: The lookahead's planned sequence: the object's footprint after each planned push.
        self.ghosts: viser.LineSegmentsHandle = scene.add_line_segments(
            "/plan/ghosts", np.zeros((1, 2, 3)), colors=GHOST_RGB, thickness=0.002,
            visible=False,
        )  # fmt: skip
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
        self._target: np.ndarray | None = None  # the target placed: (x, y) or (x, y, θ)
        self._placed_heading = 0.0  # the turn the scene gave the target's control (rad)
        self._heading = 0.0  # the object's heading at the latest look (rad)
        #: the object's outline about its centroid, in its own axes: (K, 2)
        self._footprint: np.ndarray | None = None
        self._trial: Trial | None = None  # the trial whose map gives the footprint, if any

    def on_pick(
        self,
        pick: Callable[[int, np.ndarray], None],
        click: Callable[[int, np.ndarray], None] | None = None,
        join: Callable[[int, np.ndarray], None] | None = None,
    ) -> None:
        """Call `pick(client_id, target)` when a tab drops the target: (x, y), or (x, y, θ) once
        its ring was turned (or the target already had a heading); `click(client_id, xy)`
        (default: `pick`) when it clicks the table, and `join(client_id, xy)` (default:
        `click`) when it clicks with Shift (or Ctrl / Cmd) held."""
        clicked = click or pick
        joined = join or clicked

        @self.target.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.phase == "end" or event.phase is None:
                x, y, _ = event.target.position
                heading = quaternion_yaw(event.target.wxyz)
                turned = abs(math.remainder(heading - self._placed_heading, math.tau))
                if turned > ROTATED_RAD or self.target_heading is not None:
                    pick(event.client_id, np.array([x, y, heading]))
                else:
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

    @property
    def target_heading(self) -> float | None:
        """The placed target's heading (rad); None for a position target or none."""
        target = self._target
        return None if target is None or len(target) < 3 else float(target[2])

    def place_target(self, target: np.ndarray | tuple[float, ...] | None) -> None:
        """The target at (x, y), turned to θ for a pose (x, y, θ), else to the object's
        heading; with the object's footprint on it once known. None hides it."""
        self._target = None if target is None else np.array(target, dtype=float)
        if target is not None:
            self.target.position = (float(target[0]), float(target[1]),
                                    self.table_z + TARGET_LIFT_M)  # fmt: skip
            self._turn_target()
        self.target.visible = target is not None

    def _turn_target(self) -> None:
        """The target's control turned to its heading (the object's, for a position target)
        and its footprint drawn (solid for a pose, faded for any heading)."""
        heading = self.target_heading
        self._placed_heading = self._heading if heading is None else heading
        self.target.wxyz = yaw_quaternion(self._placed_heading)
        if self._footprint is not None:
            self.target_outline.points = ring_segments(self._footprint, 0.0)  # its own frame
            rgb = TARGET_RGB if heading is not None else ANY_HEADING_RGB
            self.target_outline.colors = np.array(rgb, np.uint8)
        self.target_outline.visible = self._footprint is not None

    def show_trial(self, trial: Trial) -> None:
        """A new trial (or target): its map's outline is the footprint, its target placed, the
        last plan's ghosts gone."""
        self._trial = trial
        self._footprint = trial.outline_at(np.zeros(3))
        self._heading = float(trial.pose[2])
        self.ghosts.visible = False
        self.place_target(trial.target)

    def forget_trial(self) -> None:
        """Another object (or one joined from pieces): the footprint follows the looks again."""
        self._trial = None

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
        self.object_frame.wxyz = yaw_quaternion(th)
        self._heading = th
        if self._trial is None:  # no map yet: the footprint is the outline seen, in its axes
            c, s_ = math.cos(th), math.sin(th)
            self._footprint = (ring[:-1, :2] - [x, y]) @ np.array([[c, -s_], [s_, c]])
        if self._target is not None and (self._trial is None or self.target_heading is None):
            self._turn_target()  # a new footprint, or a position target at the new heading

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
        self.show_ghosts(trial)
        mechanics = trial.mechanics()
        if mechanics is not None:  # the identified pressure centre, a marker on the object
            x, y = mechanics["pressure_centre_m"]
            lift = max(self._top_z, self.table_z + NEXT_LIFT_M) + 0.004  # on top of the object
            self.pressure_centre.position = (x, y, lift)
        self.pressure_centre.visible = mechanics is not None

    def show_ghosts(self, trial: Trial) -> None:
        """The trial's planned sequence (the lookahead's) as the object's footprint at each
        predicted pose, faded; hidden for a greedy planner's single push."""
        sequence = trial.sequence
        if sequence is not None and len(sequence.poses):
            z = self.table_z + GHOST_LIFT_M
            self.ghosts.points = np.concatenate(
                [ring_segments(trial.outline_at(pose), z) for pose in sequence.poses]
            )
        self.ghosts.visible = sequence is not None and len(sequence.poses) > 0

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
