"""Choosing the object to push among those a frame shows: the only one wholly in view, the one
at a table point, or the largest; several and no choice is refused, listing them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.errors import NoObjectThereError, SeveralObjectsError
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
    ) -> Perception:
        """The object at `pick` (table frame, within `tolerance`), the largest, or the only one
        wholly in view; checked whole (none wholly in view is refused as cut off, not as a
        choice to make). The others are kept with it (`others`). Several and no choice is a
        `SeveralObjectsError`, whose advice the caller words (`advised`)."""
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
