"""A rig's camera and safety-wrapped pusher as the planner's `Table` (stand-ins and real robot)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from calibration.errors import ChoiceError, SeveralObjectsError
from hardware.errors import InvalidInputError
from hardware.look import still_frame
from hardware.safety import SafePusher
from hardware.types import PushCommand, ToolPose
from pushbot.errors import PathBlockedError
from pushbot.model.affordance import make_actions
from pushbot.planning.obstacles import OBSTACLE_MARGIN_M, STANDOFF_M
from pushbot.planning.trial import View
from pushbot.rig.heights import PushHeights, push_heights

#: The first look's search grid over the workspace (m).
SEARCH_STEP_M = 0.06
#: How far inside the workspace's x, y limits prior pushes keep the whole object (m).
REACH_MARGIN_M = 0.03
#: How far from its last position a tracked object is looked for before it counts as lost.
SEARCH_RADIUS_M = 0.15
#: Between looks the tracked object is the one within this distance of its last position (m;
#: `SEARCH_RADIUS_M` when it is the only object in view).
TRACK_TOLERANCE_M = 0.05


class RigTable:
    """A rig's camera and pusher as a `Table`: every push through the safety layer, every pose
    from perception (the same code drives the stand-ins and a real robot).

    Before each look the arm takes the camera over the object's last position and waits until
    it has settled; pushes are the push primitive at heights above the fitted table plane that
    follow from the object's measured height (`pushbot.rig.heights`).
    """

    def __init__(self, rig: Any, speed: float = 0.02, look_height: float = 0.25) -> None:
        from calibration.perception import PerceptionConfig
        from calibration.tracking import RotationTracker
        from pushbot.rig.build import mount_transform

        self.rig = rig
        limits = rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        # up to 15 cm: the pusher tip itself, in view below the camera, is higher
        self.perception = PerceptionConfig((x0, x1, y0, y1), max_height=0.15)
        self.tracker = RotationTracker()
        self.mount = mount_transform(rig.config)
        self.speed, self.look_height = speed, look_height
        #: From the latest look: the heights to push this object at.
        self.heights: PushHeights | None = None
        self.T_world_table: np.ndarray | None = None
        #: The θ frame the tracker is in: the session whose reference it continues, if any.
        self.frame: str | None = None
        self.last_frame: Any = None  # the Frame and Perception of the latest look
        self.last_perception: Any = None
        #: The table point (x, y) of the object the operator chose, until it is found, and the
        #: points of the pieces to join to it.
        self.chosen_xy: np.ndarray | None = None
        self.join_xy: list[np.ndarray] = []
        #: For an object joined from pieces: each piece's centroid at the latest look (the
        #: pieces are joined again at every look).
        self.parts_xy: list[np.ndarray] = []
        #: Every object the latest look saw (a `TableObjects`, the pushed one among them) and
        #: its frame.
        self.candidates: Any = None
        self.candidates_frame: Any = None
        self.last_xy = np.array(rig.pusher.home_pose.position[:2]) + self.mount[:2, 3]
        self._tracked_xy = self.last_xy.copy()  # where the pushed object was last seen
        #: The latest push, until the look after it: the object's pose before (x, y, θ), the
        #: contact point and where the pusher's tip ended (table frame).
        self._pushed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.last_pose: np.ndarray | None = None  # the pushed object's, at the latest look

    def choose(self, xy: np.ndarray, join: list[np.ndarray] | tuple = ()) -> None:
        """Push the object at table point `xy` from the next look on, with the pieces at the
        points `join` joined to it (a new object: its θ is tracked afresh)."""
        from calibration.tracking import RotationTracker

        self.chosen_xy = np.asarray(xy, dtype=float)[:2].copy()
        self.join_xy = [np.asarray(p, dtype=float)[:2].copy() for p in join]
        self.parts_xy = []
        self.tracker = RotationTracker()
        self.last_pose, self._pushed = None, None
        self.frame = None  # no session's θ frame any more: a session restores its own
        self.last_xy = self.chosen_xy.copy()

    def join_at(self, xy: np.ndarray) -> Any:
        """Join the piece at table point `xy`, as the latest look saw it, to the object being
        pushed (perception saw it in pieces); from the next look on the joined object is the
        one tracked, pushed and recorded (its θ tracked afresh). Refused (`ChoiceError`, one
        line) with no object chosen yet, a point off the workspace or on no object, a piece
        already part of it, or one further than 3 cm from it (another object)."""
        from calibration.errors import ChoiceError

        seen, chosen = self.candidates, self.last_perception
        if seen is None or chosen is None or seen.chosen is not chosen:
            raise ChoiceError("choose the object first (click it), then shift-click the pieces "
                              "to join to it")  # fmt: skip
        whole = seen.join([chosen.inside_point(), (float(xy[0]), float(xy[1]))])
        seen.chosen = whole
        whole.others = [o for o in seen.objects if o is not whole]
        parts = [np.asarray(p, dtype=float) for p in whole.parts_xy]
        self.choose(parts[0], join=parts[1:])
        return whole

    @property
    def others(self) -> list[Any]:
        """The objects other than the pushed one, as the latest look saw them."""
        return self.last_perception.others if self.last_perception is not None else []

    def blocked(
        self, starts: np.ndarray, ends: np.ndarray, turns: np.ndarray | None = None
    ) -> np.ndarray:
        """(N,) bool: which pushes (pusher start and end, table frame) would hit another object
        seen at the latest look: the tip's path from where it descends (with its radius) or the
        pushed object's hull carried the push's length along it (and turned by up to `turns`,
        rad, where given), `OBSTACLE_MARGIN_M` apart."""
        from pushbot.planning.obstacles import blocked_pushes

        seen = self.last_perception
        if seen is None or not seen.others:
            return np.zeros(len(starts), bool)
        tip = self.rig.config.pusher.tip_radius
        return blocked_pushes(seen, seen.others, starts, ends, STANDOFF_M, tip,
                              OBSTACLE_MARGIN_M, turns)  # fmt: skip

    def obstacle_outlines(self) -> list[np.ndarray]:
        """The footprints of the objects other than the pushed one at the latest look (table
        frame; each part of each), for planners that keep clear of them."""
        from pushbot.planning.obstacles import outline

        rings = []
        for other in self.others:
            shape = outline(other)
            for part in getattr(shape, "geoms", [shape]):
                if hasattr(part, "exterior"):
                    rings.append(np.asarray(part.exterior.coords))
        return rings

    @property
    def workspace(self) -> tuple[Any, Any]:
        """Where the object must stay: `reach_box()`."""
        return self.reach_box()

    def reach_box(self, margin: float = REACH_MARGIN_M) -> tuple[Any, Any]:
        """((x0, y0), (x1, y1)): where the whole object stays in the camera's view from a look
        pose, which is clamped to the workspace: its x, y less `margin` (prior pushes keep the
        object in it)."""
        x0, x1, y0, y1 = self.perception.workspace
        return (x0 + margin, y0 + margin), (x1 - margin, y1 - margin)

    def _look_pose(self) -> ToolPose:
        """A tool pose whose camera looks straight down at the last known object position."""
        limits = self.rig.config.safety
        x, y = self.last_xy - self.mount[:2, 3]
        x = float(np.clip(x, limits.workspace_min[0], limits.workspace_max[0]))
        y = float(np.clip(y, limits.workspace_min[1], limits.workspace_max[1]))
        return ToolPose.pointing_down(x, y, limits.table_z + self.look_height)

    def observe(self) -> View:
        """The object as the camera sees it from above its last position. Where it is not (the
        first look, or it moved), the workspace is searched: a 6 cm grid, nearest first (within
        15 cm once tracked), until the object is wholly in view. An object too flat or too tall
        for the pusher is refused (`ObjectUnfitError`)."""
        self.heights = None  # until this look's object is measured and accepted
        self._tracked_xy = self.last_xy.copy()  # the search moves the camera's aim, not this
        view = self._search()
        self.heights = push_heights(self.last_perception.height_m, self.rig.config.pusher,
                                    self.rig.config.safety, self.perception.max_height)  # fmt: skip
        return view

    def _search(self) -> View:
        try:
            return self._observe()
        except ChoiceError:
            raise  # the operator must choose (again): searching elsewhere would not help
        except InvalidInputError:
            pass
        limits = self.rig.config.safety
        (x0, y0, _), (x1, y1, _) = limits.workspace_min, limits.workspace_max
        grid = np.stack(
            np.meshgrid(
                np.arange(x0, x1 + 1e-9, SEARCH_STEP_M), np.arange(y0, y1 + 1e-9, SEARCH_STEP_M)
            ),
            -1,
        ).reshape(-1, 2)
        start = self.last_xy.copy()
        distance = np.linalg.norm(grid - start, axis=1)
        if self.tracker.theta is not None:  # tracked so far: it cannot have gone far
            grid, distance = grid[distance < SEARCH_RADIUS_M], distance[distance < SEARCH_RADIUS_M]
        spots = grid[np.argsort(distance)]
        last: Exception | None = None
        for spot in spots:
            self.last_xy = np.asarray(spot, dtype=float)  # the camera over this table point
            try:
                return self._observe()
            except ChoiceError:
                raise
            except InvalidInputError as exc:
                last = exc
        raise InvalidInputError(f"could not find the object in the workspace ({last})")

    def _observe(self) -> View:
        from calibration.perception import perceive_objects

        pusher, camera = self.rig.pusher, self.rig.config.camera
        pusher.move_to(self._look_pose(), pusher.travel_speed)
        frame = still_frame(self.rig.camera, pusher, camera.settle_s, camera.timeout_s).frame
        objects = perceive_objects(frame.depth, frame.intrinsics, frame.T_base_camera,
                                   self.perception, self.T_world_table, frame.colour)  # fmt: skip
        if isinstance(pusher, SafePusher):  # the safety layer's floor follows the fitted plane
            pusher.use_table_plane(objects.T_world_table, self.rig.config.pusher.tip_radius)
        try:
            result = self._pick(objects)
        except InvalidInputError:  # none to push here: the objects are shown all the same
            self.candidates_frame, self.candidates = frame, objects
            raise
        self.chosen_xy, self.join_xy = None, []  # found: from now on it is tracked
        self.parts_xy = list(result.parts_xy)
        self.T_world_table = result.T_world_table
        self.last_frame, self.last_perception = frame, result
        self.candidates_frame, self.candidates = frame, objects  # the frame first: a watcher
        # reads `candidates`, then its frame
        theta = self.tracker.update(result.mask_topdown, float(result.pose[2]),
                                    self._contact_cue(result.pose[:2]))  # fmt: skip
        self._pushed = None
        self.last_xy = result.pose[:2].copy()
        pose = np.array([result.pose[0], result.pose[1], theta])
        self.last_pose = pose
        return View(result.mask_topdown, result.centre, pose)

    def _contact_cue(self, centroid: np.ndarray) -> Any:
        """After a push, a score for each θ the new mask fits (a symmetric object fits several):
        how far the object's pushed point would then be from where the pusher's tip ended. A
        turn by a symmetry's angle looks the same in the mask, not at the contact (the cross
        and the star were tracked 90° and 72° off by the nearest-θ rule alone)."""
        if self._pushed is None:
            return None
        before, contact, end = self._pushed
        c, s = math.cos(-before[2]), math.sin(-before[2])
        d = contact - before[:2]
        on_object = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])

        def distance(theta: float) -> float:
            c, s = math.cos(theta), math.sin(theta)
            at = centroid + np.array([c * on_object[0] - s * on_object[1],
                                      s * on_object[0] + c * on_object[1]])  # fmt: skip
            return float(np.linalg.norm(at - end))

        return distance

    def _approach(self, seen: Any) -> float:
        """How high above the table the tool travels to and from a push: above the pushed
        object and above every other object seen (the travel moves are straight lines from and
        to the look pose, which may pass over them)."""
        tallest = max([o.height_m for o in seen.others], default=0.0)
        pusher, limits = self.rig.config.pusher, self.rig.config.safety
        return max(self.heights.approach, tallest + pusher.tip_radius + limits.object_clearance)

    def _pick(self, objects: Any) -> Any:
        """The object to push among those seen: the one tracked so far (nearest its last
        position), the one the operator chose, or the only one; several and no choice is
        refused (`SeveralObjectsError`), naming them."""
        if self.tracker.theta is not None:
            try:
                # alone in view it may have slid further than among others
                near = SEARCH_RADIUS_M if len(objects.objects) == 1 else TRACK_TOLERANCE_M
                if self.parts_xy:
                    return self._rejoin(objects, near)
                return objects.choose(tuple(self._tracked_xy), tolerance=near)
            except ChoiceError as exc:  # not in this view: the search goes on
                raise InvalidInputError(str(exc)) from None
        if self.chosen_xy is not None:
            return objects.choose(tuple(self.chosen_xy), join=[tuple(p) for p in self.join_xy])
        try:
            return objects.choose()
        except SeveralObjectsError as exc:
            advice = "choose the one to push (click it in the UI, or --pick X,Y)"
            raise exc.advised(advice) from None

    def _rejoin(self, objects: Any, near: float) -> Any:
        """The tracked object that was joined from pieces, joined again: the piece nearest
        where its first piece was (within `near`), and the pieces where the others were,
        moved as that one moved (each within `PICK_TOLERANCE_M`; one not seen is left out, and
        pieces that perception now sees as one are one)."""
        from calibration.choice import PICK_TOLERANCE_M

        first = objects.at(tuple(self.parts_xy[0]), near)
        moved = first.pose[:2] - self.parts_xy[0]
        pieces = [first]
        for xy in self.parts_xy[1:]:
            target = tuple(xy + moved)
            distances = [o.distance_to(target) for o in objects.objects]
            best = int(np.argmin(distances))
            piece = objects.objects[best]
            if distances[best] <= PICK_TOLERANCE_M and all(piece is not p for p in pieces):
                pieces.append(piece)
        points = [tuple(p.pose[:2]) for p in pieces]
        return objects.choose(points[0], tolerance=near, join=points[1:])

    def push(self, contact: np.ndarray, normal: np.ndarray, angle: float, length: float) -> None:
        """One push, at the heights of the latest look's object."""
        if self.heights is None:
            raise InvalidInputError("look at the object before pushing it (its height is unknown)")
        actions = make_actions(contact[None], normal[None], np.array([angle]), length)
        T = self.T_world_table if self.T_world_table is not None else np.eye(4)

        def base(xy: np.ndarray) -> np.ndarray:
            return (T @ np.array([xy[0], xy[1], 0.0, 1.0]))[:3]

        if self.blocked(actions.starts, actions.ends)[0]:
            raise PathBlockedError(
                "the push would hit another object on the table; refused before moving"
            )
        start, end = base(actions.starts[0]), base(actions.ends[0])
        # The tip comes down STANDOFF_M further back along the push than the dataset's 1 mm
        # (a few mm of perception or hand-eye error would put it on the object's top): the push
        # then covers that distance first, so it meets the object where and as it would have.
        direction = (end - start) / max(float(np.linalg.norm(end - start)), 1e-9)
        start = start - STANDOFF_M * direction
        # A tilted table is higher on one side: the heights count from its highest point under
        # the push line and the tip, as the safety layer's floor does (and under the object,
        # for the approach).
        seen = self.last_perception  # the look that measured the heights
        normal = T[:3, 2]
        slope = float(np.hypot(normal[0], normal[1]) / max(abs(normal[2]), 1e-9))
        tip = self.rig.config.pusher.tip_radius
        line_z = max(float(start[2]), float(end[2])) + tip * slope
        object_z = float(base(seen.pose[:2])[2]) + float(np.hypot(*seen.extent_m)) / 2 * slope
        command = PushCommand(
            start=(float(start[0]), float(start[1])),
            end=(float(end[0]), float(end[1])),
            push_z=line_z + self.heights.push,
            approach_z=max(line_z, object_z) + self._approach(seen),
            speed=self.speed,
            travel_speed=self.rig.pusher.travel_speed,
        )
        self.rig.pusher.push(command)
        if self.last_pose is not None:
            self._pushed = (self.last_pose.copy(), np.asarray(contact, float)[:2].copy(),
                            actions.ends[0].copy())  # fmt: skip
