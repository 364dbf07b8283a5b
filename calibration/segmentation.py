"""Which camera pixels are objects on the table, and which object each one is (image space).

Depth finds the objects: pixels well above the fitted table plane, less the side walls a tilted
view sees. Colour, where the frame has it, finds what depth cannot: a table colour model is
learnt from the plane's own inliers (a robust Gaussian in CIELAB's chroma, a, b, so a shadow,
which darkens the table without changing its hue, stays table) and pixels near the depth mask
whose colour is not the table's are kept, as are holes with no depth return. Table-coloured
holes at table height stay holes. Objects are then split into instances: apart by gaps, and
where they touch, by a step in depth or a change of colour between them.
"""

from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np

SQUARE3 = np.ones((3, 3), np.uint8)
#: The table colour model is fitted on every 4th plane inlier, trimmed at 3 sigma, 3 times.
COLOUR_SAMPLE_STRIDE = 4
COLOUR_TRIM_SIGMA = 3.0
#: Fewer plane inliers than this and no colour model is made (the frame counts as depth-only).
MIN_TABLE_PIXELS = 500


class SegmentationParams(Protocol):
    """The thresholds the segmentation reads (`PerceptionConfig` has them; metres unless
    named)."""

    min_height: float
    max_height: float
    wall_step: float
    wall_fraction: float
    plane_distance: float
    #: A pixel's colour is not the table's beyond this many sigma of the table's chroma.
    colour_sigma: float
    #: Colour adds pixels up to this many pixels from what depth found.
    colour_grow_px: int
    #: Touching objects are split where depth steps by more than this between them.
    split_step: float


#: A blob counts only with this many depth-found pixels in it (colour alone is a stain).
MIN_SEED_PX = 30


class TableColour:
    """A robust Gaussian model of the table's chroma (CIELAB a, b), from plane inliers."""

    def __init__(self, mean: np.ndarray, inverse_cov: np.ndarray) -> None:
        self.mean, self.inverse_cov = mean, inverse_cov

    @classmethod
    def fit(cls, colour: np.ndarray, table: np.ndarray) -> TableColour | None:
        """From the (H, W, 3) RGB image's pixels where `table` is set (every 4th row and
        column of them); None if too few."""
        step = COLOUR_SAMPLE_STRIDE
        rgb = np.ascontiguousarray(colour[::step, ::step][table[::step, ::step]])
        if len(rgb) < MIN_TABLE_PIXELS // step**2:
            return None
        samples = cv2.cvtColor(rgb[None], cv2.COLOR_RGB2LAB)[0, :, 1:].astype(np.float32)
        keep = np.ones(len(samples), bool)
        for _ in range(3):
            mean = samples[keep].mean(axis=0)
            inverse = np.linalg.inv(np.cov(samples[keep].T) + np.eye(2))
            keep = _mahalanobis2(samples, mean, inverse) < COLOUR_TRIM_SIGMA**2
            if keep.sum() < 10:
                return None
        return cls(mean, inverse)

    def sigmas(self, colour: np.ndarray) -> np.ndarray:
        """How many sigma each RGB pixel's chroma is from the table's."""
        lab = cv2.cvtColor(np.ascontiguousarray(colour), cv2.COLOR_RGB2LAB)
        return np.sqrt(_mahalanobis2(lab[..., 1:].astype(np.float32), self.mean, self.inverse_cov))


def _mahalanobis2(x: np.ndarray, mean: np.ndarray, inverse: np.ndarray) -> np.ndarray:
    a, b = x[..., 0] - mean[0], x[..., 1] - mean[1]
    return inverse[0, 0] * a * a + 2 * inverse[0, 1] * a * b + inverse[1, 1] * b * b


def object_region(
    high: np.ndarray, min_pixels: int, margin: int
) -> tuple[slice, slice] | None:
    """The image rectangle around every blob of `high` of `min_pixels` or more, `margin`
    pixels wider (the rest of the work is done in it); None if there is no such blob."""
    count, _, stats, _ = cv2.connectedComponentsWithStats(high.astype(np.uint8), connectivity=8)
    blobs = stats[1:][stats[1:, cv2.CC_STAT_AREA] >= min_pixels]
    if len(blobs) == 0:
        return None
    c0 = int(blobs[:, cv2.CC_STAT_LEFT].min()) - margin
    r0 = int(blobs[:, cv2.CC_STAT_TOP].min()) - margin
    c1 = int((blobs[:, cv2.CC_STAT_LEFT] + blobs[:, cv2.CC_STAT_WIDTH]).max()) + margin
    r1 = int((blobs[:, cv2.CC_STAT_TOP] + blobs[:, cv2.CC_STAT_HEIGHT]).max()) + margin
    height, width = high.shape
    return slice(max(r0, 0), min(r1, height)), slice(max(c0, 0), min(c1, width))


def object_pixels(
    heights: np.ndarray,
    in_box: np.ndarray,
    colour: np.ndarray | None,
    model: TableColour | None,
    params: SegmentationParams,
) -> np.ndarray:
    """(H, W) bool: the pixels of any object. `heights` is the table-frame z of each pixel
    (NaN: no depth); `colour` the registered RGB image, `model` its table's colour."""
    valid = np.isfinite(heights)
    z = np.where(valid, heights, 0.0).astype(np.float32)
    high = in_box & valid & (z > params.min_height) & (z < params.max_height)
    wall = side_walls(z, high, params)
    seed = cv2.morphologyEx((high & ~wall).astype(np.uint8), cv2.MORPH_OPEN, SQUARE3) > 0
    table_like = None
    if model is not None and colour is not None:
        off_table = model.sigmas(colour) > params.colour_sigma
        table_like = in_box & valid & (np.abs(z) < params.plane_distance) & ~off_table
        size = 2 * params.colour_grow_px + 1
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        near = cv2.dilate(seed.astype(np.uint8), disc) > 0
        weak = in_box & ~table_like & ~wall & off_table & (near | ~valid)
        weak &= ~valid | ((z > -params.plane_distance) & (z < params.max_height))
        candidate = seed | weak
    else:
        candidate = seed | (in_box & ~valid)  # no return: maybe object, if it joins one
    candidate = cv2.morphologyEx(candidate.astype(np.uint8), cv2.MORPH_CLOSE, SQUARE3)
    candidate &= in_box.astype(np.uint8)
    count, labels, _, _ = cv2.connectedComponentsWithStats(candidate, connectivity=8)
    seeded = np.bincount(labels.ravel(), weights=seed.ravel(), minlength=count)
    keep = seeded >= MIN_SEED_PX
    keep[0] = False
    mask = cv2.morphologyEx(keep[labels].astype(np.uint8), cv2.MORPH_OPEN, SQUARE3) > 0
    return fill_holes(mask, table_like)


def side_walls(z: np.ndarray, on: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Pixels on a ramp steeper than `wall_step` per pixel, below `wall_fraction` of the local
    top: side walls and mixed edge pixels, not the silhouette from above."""
    h = np.where(on, z, 0).astype(np.float32)
    low = cv2.erode(np.where(on, h, np.inf).astype(np.float32), SQUARE3)
    step = cv2.dilate(h, SQUARE3) - low
    top = cv2.dilate(h, np.ones((5, 5), np.uint8))
    return on & (step > params.wall_step) & (h < params.wall_fraction * top)


def fill_holes(mask: np.ndarray, table_like: np.ndarray | None = None) -> np.ndarray:
    """Fill the holes of `mask` (background not connected to the border), except the holes
    that are mostly `table_like` (the table seen through the object, as between a clamp's
    jaws)."""
    padded = np.pad(mask.astype(np.uint8), 1)
    cv2.floodFill(padded, None, (0, 0), 1)
    holes = padded[1:-1, 1:-1] == 0
    if table_like is None or not holes.any():
        return mask | holes
    count, labels, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), 4)
    table = np.bincount(labels.ravel(), weights=table_like.ravel(), minlength=count)
    fill = table < 0.5 * stats[:, cv2.CC_STAT_AREA]
    fill[0] = False
    return mask | fill[labels]


def split_instances(
    mask: np.ndarray,
    heights: np.ndarray,
    colour: np.ndarray | None,
    params: SegmentationParams,
    min_pixels: int,
) -> np.ndarray:
    """(H, W) int32 labels 1..N of the objects in `mask` (0 elsewhere): connected parts, and
    parts that touch split where depth steps by `split_step` (and, with colour, along the
    strongest colour edges between them, by a watershed from the parts' cores)."""
    mask8 = mask.astype(np.uint8)
    z = np.where(np.isfinite(heights) & mask, heights, 0).astype(np.float32)
    step = cv2.dilate(z, SQUARE3) - cv2.erode(np.where(mask, z, np.inf).astype(np.float32), SQUARE3)
    cores = mask & (step < params.split_step)
    cores = cv2.erode(cores.astype(np.uint8), SQUARE3)
    count, core_labels, stats, _ = cv2.connectedComponentsWithStats(cores, connectivity=4)
    big = stats[:, cv2.CC_STAT_AREA] >= min_pixels
    big[0] = False
    if big.sum() <= 1:  # nothing to split: connected parts as they are
        return cv2.connectedComponents(mask8, connectivity=8)[1].astype(np.int32)
    renumber = np.zeros(count, np.int32)
    renumber[big] = np.arange(2, big.sum() + 2)  # 1 is the background's marker
    markers = renumber[core_labels]
    markers[~mask] = 1
    image = colour if colour is not None else cv2.cvtColor(
        cv2.normalize(z, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8), cv2.COLOR_GRAY2RGB
    )
    cv2.watershed(np.ascontiguousarray(image), markers)
    # watershed lines (-1) and the background go to 0; a line pixel inside the mask joins its
    # nearest labelled neighbour
    labels = np.where(markers > 1, markers - 1, 0).astype(np.int32)
    lines = mask & (labels == 0)
    if lines.any():
        grown = cv2.dilate(labels.astype(np.float32), SQUARE3).astype(np.int32)
        labels[lines] = grown[lines]
    # every separate piece of the mask that no core reached keeps a label of its own
    rest = mask & (labels == 0)
    if rest.any():
        _, extra_labels = cv2.connectedComponents(rest.astype(np.uint8), connectivity=8)
        labels[rest] = extra_labels[rest] + labels.max()
    return _absorb_small(labels, min_pixels)


def _absorb_small(labels: np.ndarray, min_pixels: int) -> np.ndarray:
    """Labels of fewer than `min_pixels` pixels go to the label beside them (or are dropped);
    the rest are numbered 1..N."""
    areas = np.bincount(labels.ravel())
    small = areas < min_pixels
    small[0] = False
    if small.any():
        big = np.where(small[labels], 0, labels).astype(np.float32)
        beside = cv2.dilate(big, np.ones((5, 5), np.uint8)).astype(np.int32)
        labels = np.where(small[labels], beside, labels)
    present = np.unique(labels)
    present = present[present > 0]
    renumber = np.zeros(int(labels.max()) + 1, np.int32)
    renumber[present] = np.arange(1, len(present) + 1)
    return renumber[labels]
