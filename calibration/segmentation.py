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
SQUARE5 = np.ones((5, 5), np.uint8)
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
    #: The split's seeds are the pixels whose 3x3 neighbourhood's depth varies less than this
    #: (tops, not the ramps of side walls between them).
    core_step: float


#: A blob counts only with this many depth-found pixels in it (colour alone is a stain).
MIN_SEED_PX = 30


class TableColour:
    """A robust Gaussian model of the table's chroma (CIELAB a, b), from plane inliers."""

    def __init__(self, mean: np.ndarray, inverse_cov: np.ndarray) -> None:
        self.mean, self.inverse_cov = mean, inverse_cov

    @classmethod
    def fit(cls, colour: np.ndarray, table: np.ndarray) -> TableColour | None:
        """From the (H, W, 3) RGB image's pixels where `table`, a mask over every
        `COLOUR_SAMPLE_STRIDE`-th row and column of it, is set; None if too few."""
        rows, cols = np.nonzero(table)
        rgb = colour[rows * COLOUR_SAMPLE_STRIDE, cols * COLOUR_SAMPLE_STRIDE]
        if len(rgb) < MIN_TABLE_PIXELS // COLOUR_SAMPLE_STRIDE**2:
            return None
        lab = cv2.cvtColor(rgb[None], cv2.COLOR_RGB2LAB)[0]
        a, b = (np.ascontiguousarray(lab[:, i], dtype=np.float64) for i in (1, 2))
        keep = np.ones(len(a), bool)
        for _ in range(3):  # the mean and covariance of the kept samples, then trim
            ka, kb = a[keep], b[keep]
            mean = np.array([ka.mean(), kb.mean()])
            da, db = ka - mean[0], kb - mean[1]
            n = max(len(ka) - 1, 1)
            saa, sab, sbb = da @ da / n + 1.0, da @ db / n, db @ db / n + 1.0  # cov + I
            inverse = np.array([[sbb, -sab], [-sab, saa]]) / (saa * sbb - sab * sab)
            keep = _mahalanobis2(a, b, mean, inverse) < COLOUR_TRIM_SIGMA**2
            if keep.sum() < 10:
                return None
        return cls(mean.astype(np.float32), inverse.astype(np.float32))

    def sigmas(self, rgb: np.ndarray) -> np.ndarray:
        """How many sigma the chroma of each pixel of `rgb` ((..., 3) uint8: an image, or the
        pixels picked from one) is from the table's."""
        if rgb.size == 0:  # OpenCV refuses an empty image
            return np.zeros(rgb.shape[:-1], np.float32)
        flat = np.ascontiguousarray(rgb.reshape(1, -1, 3))
        lab = cv2.cvtColor(flat, cv2.COLOR_RGB2LAB)[0].astype(np.float32)
        distance2 = _mahalanobis2(lab[:, 1], lab[:, 2], self.mean, self.inverse_cov)
        return np.sqrt(distance2).reshape(rgb.shape[:-1])

    def unlike(self, rgb: np.ndarray, sigma: float) -> np.ndarray:
        """Whether each pixel of `rgb` is over `sigma` sigma from the table's chroma."""
        return self.sigmas(rgb) > sigma


def as_u8(mask: np.ndarray) -> np.ndarray:
    """A bool mask as 0/1 uint8 for OpenCV: a view when it is contiguous, else a copy."""
    if mask.dtype == np.bool_ and mask.flags.c_contiguous:
        return mask.view(np.uint8)
    return mask.astype(np.uint8)


def _mahalanobis2(
    a: np.ndarray, b: np.ndarray, mean: np.ndarray, inverse: np.ndarray
) -> np.ndarray:
    """The squared Mahalanobis distance of the chroma (`a`, `b`) from `mean`."""
    a, b = a - mean[0], b - mean[1]
    return inverse[0, 0] * a * a + 2 * inverse[0, 1] * a * b + inverse[1, 1] * b * b


def object_region(
    high: np.ndarray, min_pixels: int, margin: int
) -> tuple[slice, slice] | None:
    """The image rectangle around every blob of `high` of `min_pixels` or more, `margin`
    pixels wider (the rest of the work is done in it); None if there is no such blob."""
    _, _, stats, _ = cv2.connectedComponentsWithStats(as_u8(high), connectivity=8)
    blobs = stats[1:][stats[1:, cv2.CC_STAT_AREA] >= min_pixels]
    if len(blobs) == 0:
        return None
    left, top = blobs[:, cv2.CC_STAT_LEFT], blobs[:, cv2.CC_STAT_TOP]
    right, bottom = left + blobs[:, cv2.CC_STAT_WIDTH], top + blobs[:, cv2.CC_STAT_HEIGHT]
    height, width = high.shape
    return (slice(max(int(top.min()) - margin, 0), min(int(bottom.max()) + margin, height)),
            slice(max(int(left.min()) - margin, 0), min(int(right.max()) + margin, width)))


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
    z = np.where(valid, heights, 0.0).astype(np.float32, copy=False)
    high = in_box & valid & (z > params.min_height) & (z < params.max_height)
    wall = side_walls(z, high, params)
    seed = cv2.morphologyEx(as_u8(high & ~wall), cv2.MORPH_OPEN, SQUARE3) > 0
    use_colour = model is not None and colour is not None
    if use_colour:
        size = 2 * params.colour_grow_px + 1
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        near = cv2.dilate(as_u8(seed), disc) > 0
        # the colour is only needed next to what depth found, where there is no depth, and in
        # the holes: not over the whole table, nor on what depth found
        asked = in_box & ~wall & ~seed & (near | ~valid)
        off_table = np.zeros_like(asked)
        off_table[asked] = model.unlike(colour[asked], params.colour_sigma)
        weak = off_table & (~valid | ((z > -params.plane_distance) & (z < params.max_height)))
        candidate = seed | weak
    else:
        candidate = seed | (in_box & ~valid)  # no return: maybe object, if it joins one
    candidate = cv2.morphologyEx(as_u8(candidate), cv2.MORPH_CLOSE, SQUARE3)
    candidate &= as_u8(in_box)
    count, labels = cv2.connectedComponents(candidate, connectivity=8)
    seeded = np.bincount(labels.ravel(), weights=seed.ravel(), minlength=count)
    keep = seeded >= MIN_SEED_PX
    keep[0] = False
    mask = cv2.morphologyEx(as_u8(np.take(keep, labels)), cv2.MORPH_OPEN, SQUARE3) > 0
    holes = holes_of(mask)
    if not use_colour or not holes.any():
        return mask | holes
    unasked = holes & ~asked
    off_table[unasked] = model.unlike(colour[unasked], params.colour_sigma)
    table_like = in_box & valid & (np.abs(z) < params.plane_distance) & ~off_table
    return fill_holes(mask, table_like, holes)


def side_walls(z: np.ndarray, on: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Pixels on a ramp steeper than `wall_step` per pixel, below `wall_fraction` of the local
    top: side walls and mixed edge pixels, not the silhouette from above."""
    h = np.where(on, z, 0).astype(np.float32, copy=False)
    low = cv2.erode(np.where(on, h, np.inf).astype(np.float32, copy=False), SQUARE3)
    step = cv2.dilate(h, SQUARE3) - low
    top = cv2.dilate(h, SQUARE5)
    return on & (step > params.wall_step) & (h < params.wall_fraction * top)


def holes_of(mask: np.ndarray) -> np.ndarray:
    """The background of `mask` not connected to its border."""
    padded = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), np.uint8)  # np.pad: 10x slower
    padded[1:-1, 1:-1] = mask
    cv2.floodFill(padded, None, (0, 0), 1)
    return padded[1:-1, 1:-1] == 0


def fill_holes(
    mask: np.ndarray, table_like: np.ndarray | None = None, holes: np.ndarray | None = None
) -> np.ndarray:
    """Fill the holes of `mask` (background not connected to the border), except the holes
    that are mostly `table_like` (the table seen through the object, as between a clamp's
    jaws). `holes`: `holes_of(mask)`, if known."""
    holes = holes_of(mask) if holes is None else holes
    if table_like is None or not holes.any():
        return mask | holes
    count, labels = cv2.connectedComponents(as_u8(holes), connectivity=4)
    hole = labels[holes]  # each hole pixel's hole: counted there only, not over the image
    table = np.bincount(hole, weights=table_like[holes], minlength=count)
    fill = table < 0.5 * np.bincount(hole, minlength=count)
    filled = mask.copy()
    filled[holes] = fill[hole]
    return filled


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
    mask8 = as_u8(mask)
    z = np.where(np.isfinite(heights) & mask, heights, 0).astype(np.float32, copy=False)
    low = np.where(mask, z, np.inf).astype(np.float32, copy=False)
    step = cv2.dilate(z, SQUARE3) - cv2.erode(low, SQUARE3)
    cores = mask & (step < params.core_step)
    cores = cv2.erode(as_u8(cores), SQUARE3)
    count, core_labels = cv2.connectedComponents(cores, connectivity=4)  # stats: 2x slower
    big = np.bincount(core_labels.ravel(), minlength=count) >= min_pixels
    big[0] = False
    if big.sum() <= 1:  # nothing to split: connected parts as they are
        return cv2.connectedComponents(mask8, connectivity=8)[1].astype(np.int32)
    renumber = np.zeros(count, np.int32)
    renumber[big] = np.arange(2, big.sum() + 2)  # 1 is the background's marker
    markers = np.take(renumber, core_labels)  # (np.take: 2.5x faster than indexing)
    markers[~mask] = 1
    image = colour if colour is not None else cv2.cvtColor(
        cv2.normalize(z, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8), cv2.COLOR_GRAY2RGB
    )
    cv2.watershed(np.ascontiguousarray(image), markers)
    # watershed lines (-1) and the background go to 0; a line pixel inside the mask joins its
    # nearest labelled neighbour
    labels = np.where(markers > 1, markers - 1, 0).astype(np.int32, copy=False)
    lines = mask & (labels == 0)
    if lines.any():
        grown = cv2.dilate(labels.astype(np.float32), SQUARE3).astype(np.int32)
        labels[lines] = grown[lines]
    # every separate piece of the mask that no core reached keeps a label of its own
    rest = mask & (labels == 0)
    if rest.any():
        _, extra_labels = cv2.connectedComponents(as_u8(rest), connectivity=8)
        labels[rest] = extra_labels[rest] + labels.max()
    return _absorb_small(labels, min_pixels)


def _absorb_small(labels: np.ndarray, min_pixels: int) -> np.ndarray:
    """Labels of fewer than `min_pixels` pixels go to the label beside them (or are dropped);
    the rest are numbered 1..N."""
    areas = np.bincount(labels.ravel())
    small = areas < min_pixels
    small[0] = False
    if small.any():
        kept = np.arange(len(areas), dtype=np.float32)
        kept[small] = 0
        beside = cv2.dilate(np.take(kept, labels), SQUARE5).astype(np.int32)
        labels = np.where(np.take(small, labels), beside, labels)  # beside: a kept label or none
    present = (areas > 0) & ~small
    present[0] = False
    renumber = np.zeros(len(areas), np.int32)
    renumber[present] = np.arange(1, int(present.sum()) + 1)
    return np.take(renumber, labels)
