"""Pieces the operator says are one object, joined into one (`TableObjects.join`): its masks
are the pieces' together, bridged where they are apart, and its pose, size and height are
measured on them."""

from __future__ import annotations

import cv2
import numpy as np

from calibration.grid import bridge_parts, clean
from calibration.objects import Perception
from calibration.pose import mask_pose
from calibration.segmentation import as_u8

#: Joined pieces are bridged by a band this many top-down cells wide (9 mm).
BRIDGE_CELLS = 3
#: Pieces further apart than this are two objects, not pieces of one (m; perception's
#: `join_gap` too).
JOIN_MAX_GAP_M = 0.03


def join_pieces(pieces: list[Perception], min_area: float = 1e-4) -> Perception:
    """One object of `pieces` (of one frame, at least one): the union of their masks, each
    part bridged to the rest, cleaned as any object's mask is; the first piece's place."""
    first = pieces[0]
    union = np.zeros_like(first.mask_topdown)
    image = np.zeros_like(first.mask_image)
    for piece in pieces:
        union |= piece.mask_topdown
        image |= piece.mask_image
    mpp = first.metres_per_pixel
    mask = clean(bridge_parts(union, BRIDGE_CELLS), min_area, mpp)
    assert mask is not None  # the pieces were objects: none is a speck
    pose, extent = mask_pose(mask, mpp, first.centre)
    stats = {**first.stats,
             "object_points": sum(int(p.stats.get("object_points", 0)) for p in pieces),
             "joined_pieces": len(pieces)}  # fmt: skip
    return Perception(
        mask_topdown=mask,
        mask_image=image,
        pose=pose,
        area_m2=float(mask.sum() * mpp**2),
        extent_m=extent,
        height_m=max(p.height_m for p in pieces),
        T_world_table=first.T_world_table,
        centre=first.centre,
        metres_per_pixel=mpp,
        stats=stats,
        workspace=first.workspace,
        index=first.index,
        parts_xy=[xy for p in pieces for xy in (p.parts_xy or [p.pose[:2].copy()])],
    )


def gap_between(first: Perception, second: Perception) -> float:
    """The distance between two objects' top-down masks (m; 0 when they touch)."""
    x, y, w, h = cv2.boundingRect(first.mask_topdown | second.mask_topdown)
    box = (slice(y, y + h), slice(x, x + w))
    distance = cv2.distanceTransform(as_u8(first.mask_topdown[box] == 0), cv2.DIST_L2, 5)
    cells = float(distance[second.mask_topdown[box] > 0].min())
    return max(0.0, cells - 1.0) * first.metres_per_pixel
