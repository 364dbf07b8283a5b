"""Choosing the object to push among those a frame shows: the only one wholly in view, the one
at a table point, or the largest; several and no choice is refused, listing them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.errors import ChoiceError, NoObjectThereError, SeveralObjectsError
from calibration.joining import JOIN_MAX_GAP_M, gap_between, join_pieces
from calibration.objects import Perception

#: A pick must fall within this distance of an object's top-down mask (m).
PICK_TOLERANCE_M = 0.03


@dataclass
class TableObjects:
    """What one frame shows: every object on the table (largest first) and the table."""

    objects: list[Perception]
    T_world_table: np.ndarray
    used_colour: bool
    #: The one `choose` chose, once it has.
    chosen: Perception | None = None

    def choose(
        self,
        pick: tuple[float, float] | None = None,
        largest: bool = False,
        tolerance: float = PICK_TOLERANCE_M,
        join: list[tuple[float, float]] | tuple = (),
    ) -> Perception:
        """The object at `pick` (table frame, within `tolerance`; with the pieces at the
        points `join` joined to it, `join`), the largest, or the only one wholly in view;
        checked whole (none wholly in view is refused as cut off, not as a choice to make).
        The others are kept with it (`others`). Several and no choice is a
        `SeveralObjectsError`, whose advice the caller words (`advised`)."""
        if join and pick is None:
            raise ChoiceError("pieces to join need the object they join: pick it first")
        if join:
            self.join([pick, *join], tolerance)
        whole = [o for o in self.objects if o.is_whole()]
        if pick is not None:
            chosen = self.at(pick, tolerance)
        elif largest:
            chosen = (whole or self.objects)[0]
        elif len(whole) <= 1:  # none whole: the largest's cut is refused (look elsewhere)
            chosen = (whole or self.objects)[0]
        else:
            raise SeveralObjectsError(f"{len(self.objects)} objects on the table: {self.listing()}")
        chosen.check_whole()
        chosen.others = [o for o in self.objects if o is not chosen]
        self.chosen = chosen
        return chosen

    def join(self, points: list[tuple[float, float]], tolerance: float = PICK_TOLERANCE_M,
             max_gap: float = JOIN_MAX_GAP_M) -> Perception:
        """Join the objects at `points` (table frame) into one, which takes their place among
        the objects; refused (one line) for a point off the workspace or at no object, points
        that all fall on one object (they join nothing), and pieces further than `max_gap`
        from the rest (two objects, not pieces of one)."""
        pieces: list[Perception] = []
        for xy in points:
            self._check_on_table(xy)
            piece = self.at(xy, tolerance)
            if all(piece is not p for p in pieces):
                pieces.append(piece)
        if len(pieces) < 2:
            number = self.objects.index(pieces[0]) + 1
            raise ChoiceError(
                f"the points {_points(points)} all fall on object #{number}: they join nothing"
            )
        for i, piece in enumerate(pieces[1:], start=1):
            gap = min(gap_between(piece, other) for other in pieces[:i])
            if gap > max_gap:
                number = self.objects.index(piece) + 1
                raise ChoiceError(
                    f"object #{number} at ({piece.pose[0]:.3f}, {piece.pose[1]:.3f}) m is "
                    f"{gap * 100:.1f} cm from the other pieces picked (at most "
                    f"{max_gap * 100:.0f} cm): they are two objects, not pieces of one"
                )
        whole = join_pieces(pieces)
        self.objects = [whole] + [o for o in self.objects
                                  if all(o is not p for p in pieces)]  # fmt: skip
        self.objects.sort(key=lambda o: -o.area_m2)
        for index, found in enumerate(self.objects):
            found.index = index
        return whole

    def _check_on_table(self, xy: tuple[float, float]) -> None:
        workspace = self.objects[0].workspace if self.objects else None
        if workspace is None:
            return
        x0, x1, y0, y1 = workspace
        if not (x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1):
            raise NoObjectThereError(
                f"({xy[0]:.3f}, {xy[1]:.3f}) m is off the table: the workspace is x {x0:.2f} to "
                f"{x1:.2f} m, y {y0:.2f} to {y1:.2f} m"
            )

    def at(self, xy: tuple[float, float], tolerance: float = PICK_TOLERANCE_M) -> Perception:
        """The object whose top-down mask is nearest `xy`, within `tolerance`, else refused."""
        distances = [o.distance_to(xy) for o in self.objects]
        best = int(np.argmin(distances))
        if distances[best] > tolerance:
            raise NoObjectThereError(
                f"no object at ({xy[0]:.3f}, {xy[1]:.3f}) m (nearest {distances[best] * 100:.1f}"
                f" cm away); the objects: {self.listing()}"
            )
        return self.objects[best]

    def listing(self) -> str:
        return "; ".join(
            f"#{i + 1} at ({o.pose[0]:.3f}, {o.pose[1]:.3f}) m, {o.area_m2 * 1e4:.0f} cm²"
            for i, o in enumerate(self.objects)
        )

    def union_image(self, objects: list[Perception] | None = None) -> np.ndarray:
        """(H, W) uint8 0/255: the image masks of `objects` (default: every one) together."""
        return union_image(self.objects if objects is None else objects, self.objects[0])


def union_image(objects: list[Perception], like: Perception) -> np.ndarray:
    """(H, W) uint8 0/255: the objects' image masks together (of `like`'s size)."""
    out = np.zeros_like(like.mask_image)
    for o in objects:
        out |= o.mask_image
    return out


def _points(points: list[tuple[float, float]]) -> str:
    return ", ".join(f"({x:.3f}, {y:.3f})" for x, y in points)
