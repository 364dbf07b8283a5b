"""Points onto the top-down mask grid: each point's cell, the points seen per cell, and one
object's cells from its points, cleaned (gaps closed, specks dropped, holes filled)."""

from __future__ import annotations

import cv2
import numpy as np

from calibration.segmentation import as_u8, fill_holes
from pushbot_base.topdown import pixel_to_world

_CROSS3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


def flat_cells(
    x: np.ndarray, y: np.ndarray, size: int, metres_per_pixel: float, centre: tuple[float, float]
) -> np.ndarray:
    """row * size + col of each point's (x, y) cell of a `size`-cell mask centred on `centre`;
    -1 outside the mask."""
    cx, cy = centre
    half, scale = size / 2.0, 1.0 / metres_per_pixel
    col = np.floor((x - np.float32(cx)) * np.float32(scale) + np.float32(half)).astype(np.int32)
    row = np.floor((np.float32(cy) - y) * np.float32(scale) + np.float32(half)).astype(np.int32)
    ok = (col >= 0) & (col < size) & (row >= 0) & (row < size)
    row *= size
    row += col
    row[~ok] = -1
    return row


def cell_counts(flat: np.ndarray, size: int) -> np.ndarray:
    """(size, size): how many of the `flat_cells` fall in each cell."""
    return np.bincount(flat[flat >= 0], minlength=size * size).reshape(size, size)


def rasterise(rows: np.ndarray, cols: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """The object's cells in a box of the grid, from its points' cells (`rows`, `cols` in the
    box) and the points `seen` in each of the box's cells. A cell is the object's when most of
    the points seen in it are (an unbiased edge: a cell the object only grazes is mostly
    table); a cell without table points (occluded) counts as soon as it has object points."""
    height, width = seen.shape
    on_object = np.bincount(rows * width + cols, minlength=height * width).reshape(seen.shape)
    return as_u8((on_object > 0) & (2 * on_object >= seen))


def clean(raw: np.ndarray, min_area: float, metres_per_pixel: float) -> np.ndarray | None:
    """One object's top-down cells: small gaps closed, its largest part and the parts near it
    (specks under `min_area` m² dropped), holes filled (the pushed outline is the outer one);
    None for a speck."""
    closed = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, _CROSS3)
    count, labels = cv2.connectedComponents(closed, connectivity=8)  # (with stats: 2x slower)
    blobs = np.bincount(labels.ravel(), minlength=count) >= (min_area / metres_per_pixel**2)
    blobs[0] = False
    if not blobs.any():
        return None
    body = np.take(blobs.astype(np.uint8), labels)
    body = cv2.morphologyEx(body, cv2.MORPH_CLOSE, _CROSS3)
    return fill_holes(body > 0).astype(np.uint8)


def touches_edge(
    mask: np.ndarray,
    workspace: tuple[float, float, float, float],
    metres_per_pixel: float,
    centre: tuple[float, float],
) -> bool:
    """Whether the mask reaches within 1.5 cells of the `workspace`'s edge."""
    x0, x1, y0, y1 = workspace
    rows, cols = np.nonzero(mask)
    xy = pixel_to_world(np.stack([rows, cols], 1), metres_per_pixel, mask.shape[0], centre)
    margin = 1.5 * metres_per_pixel
    return bool(
        (xy[:, 0] < x0 + margin).any()
        or (xy[:, 0] > x1 - margin).any()
        or (xy[:, 1] < y0 + margin).any()
        or (xy[:, 1] > y1 - margin).any()
    )


def bridge_parts(mask: np.ndarray, width_cells: int = 3) -> np.ndarray:
    """`mask` (uint8 0/1) with each part beyond the largest joined to the rest by a band
    `width_cells` wide along the shortest line between them (one object's outline is one
    polygon: the pieces of an object that depth saw apart are one body to push)."""
    count, labels = cv2.connectedComponents(as_u8(mask > 0), connectivity=8)
    if count <= 2:
        return mask
    out = (mask > 0).astype(np.uint8)
    areas = np.bincount(labels.ravel(), minlength=count)
    areas[0] = 0
    body = labels == int(np.argmax(areas))
    for part in np.argsort(-areas)[1:]:
        if areas[part] == 0:
            break
        piece = labels == part
        to_body = cv2.distanceTransform(as_u8(~body), cv2.DIST_L2, 5)
        rows, cols = np.nonzero(piece)
        nearest = int(np.argmin(to_body[rows, cols]))
        start = (int(cols[nearest]), int(rows[nearest]))
        to_piece = cv2.distanceTransform(as_u8(~piece), cv2.DIST_L2, 5)
        body_rows, body_cols = np.nonzero(body)
        closest = int(np.argmin(to_piece[body_rows, body_cols]))
        end = (int(body_cols[closest]), int(body_rows[closest]))
        band = np.zeros_like(out)
        cv2.line(band, start, end, 1, thickness=width_cells)
        out |= band
        body = body | piece | (band > 0)
    return out
