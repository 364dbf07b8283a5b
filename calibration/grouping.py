"""Which pieces of the objects' pixels are one object: pieces are joined unless something in
the frame says they are two (image space).

Depth breaks objects into pieces where it sees them badly: a thin handle or a jaw lower than
the detection height, a notch, a step between parts of different heights. Pieces are
therefore one object by default, and two only on evidence:

- **a gap of table between them**: the pixels between two pieces that do not touch show the
  table (at table height, and table-coloured where the frame has colour);
- **a boundary where depth steps, both sides rest on the table, and colour agrees**: two
  touching pieces (or pieces apart only by the side walls depth sees between them) whose
  heights beside the boundary differ by more than `split_step`, each with its own edge on the
  table, and, where the frame has colour, different colours on either side.

Pieces that are not touching but have the object's colour between them, at or near table
height (a jaw or a handle that depth sees as table), are joined and that colour's pixels are
the object's. Pieces further apart than `join_gap` are separate objects.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
from scipy import ndimage

from calibration.colour_cues import ColourCues, Paint
from calibration.segmentation import SQUARE3, SQUARE5, TableColour, as_u8

#: Pieces within this many pixels (8-connected distance) touch.
TOUCH_PX = 1.5
#: The heights beside a boundary are read this many pixels deep on either side (the step at
#: the boundary, not the sides' slopes further in), the colours `BAND_PX` deep.
STEP_PX = 2
BAND_PX = 4
#: A piece's edge on the table is looked for in the ring this many pixels around it.
RING_PX = 6
#: A pixel beside the objects this many times brighter or darker than the table is not the
#: table's, whatever its chroma (shadows and the mixed pixels at objects' edges darken less).
BRIDGE_BRIGHTNESS = 4.0
#: A thin piece meets another end-on when it touches it along at most this many times its
#: width.
END_ON = 1.5
#: A handle is at least this many times as long as it is wide.
HANDLE_LENGTH = 3.0
#: Pieces apart are one object's parts seen through its side walls (decided as touching) when
#: at least this fraction of the pixels between them is not at table height.
WALL_GAP_FRACTION = 0.5
#: A bridge of the object's colour between two pieces may be this much longer than the gap,
#: and join pieces up to this many times `join_gap` apart.
BRIDGE_DETOUR = 1.5
BRIDGE_REACH = 1.5


class GroupingParams(Protocol):
    """The thresholds grouping reads (`PerceptionConfig` has them; metres unless named)."""

    min_height: float
    plane_distance: float
    colour_sigma: float
    split_step: float
    #: A piece rests on the table when this fraction of the ring around it is table.
    rest_fraction: float
    #: Pieces apart by more than this are two objects (m; bridges of colour join further).
    join_gap: float
    #: A touching piece at most this wide that meets the other end-on is its handle (m).
    handle_width: float
    #: Pieces smaller than this (m²) beside a larger object are a part of it.
    min_object_area: float
    #: Two sides' colours differ when their chromaticities are further apart than this (x 100).
    colour_split: float


@dataclass(frozen=True)
class PixelEvidence:
    """What each pixel of the segmentation's rectangle shows: its height above the table (NaN:
    no depth), its colours (None: a depth-only frame) and whether it looks like the table."""

    heights: np.ndarray
    #: (H, W): each object pixel's depth step, the range of the object's heights in the 5x5
    #: pixels around it
    steps: np.ndarray
    cues: ColourCues | None  # the colours (None: a depth-only frame)
    table_paint: Paint | None  # the table's median colour (None: a depth-only frame)
    table: np.ndarray  # (H, W) bool: at table height and, with colour, table-coloured
    unlike: np.ndarray | None  # (H, W) bool: colour not the table's (None without colour)


def pixel_evidence(
    heights: np.ndarray,
    colour: np.ndarray | None,
    model: TableColour | None,
    params: GroupingParams,
    mask: np.ndarray,
    asked: np.ndarray,
) -> PixelEvidence:
    """The evidence around the objects' pixels `mask`: the table at the pixels `asked`
    (elsewhere `table` and `unlike` are False), the depth steps on `mask`."""
    valid = np.isfinite(heights)
    level = np.zeros_like(asked)
    with np.errstate(invalid="ignore"):
        level[asked] = valid[asked] & (np.abs(heights[asked]) < params.plane_distance)
    unlike = None
    if colour is not None and model is not None:
        unlike = np.zeros_like(asked)
        unlike[asked] = model.unlike(colour[asked], params.colour_sigma)
        # the table colour model is of chroma (a shadow stays table); a dark part on a white
        # table, or a white one on a grey table, differs in brightness only: far beyond what
        # a shadow does, it is not the table's either
        brightness = colour[asked].astype(np.float32).sum(axis=1)
        table_like = level[asked] & ~unlike[asked]
        if table_like.any():
            typical = float(np.median(brightness[table_like])) + 1.0
            ratio = (brightness + 1.0) / typical
            unlike[asked] |= (ratio > BRIDGE_BRIGHTNESS) | (ratio < 1.0 / BRIDGE_BRIGHTNESS)
        table = level & ~unlike
    else:
        table = level
    cues = ColourCues.of(colour) if unlike is not None else None
    table_paint = cues.paint(table) if cues is not None else None
    return PixelEvidence(heights, local_steps(heights, mask), cues, table_paint, table, unlike)


def local_steps(heights: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W) float32: the range of the heights of `mask`'s pixels in the 5x5 pixels around
    each (0 outside `mask`)."""
    z = np.where(np.isfinite(heights) & mask, heights, 0).astype(np.float32, copy=False)
    low = np.where(mask & np.isfinite(heights), z, np.inf).astype(np.float32, copy=False)
    step = cv2.dilate(z, SQUARE5) - cv2.erode(low, SQUARE5)
    return np.where(mask & np.isfinite(step), step, 0).astype(np.float32, copy=False)


def group_pieces(
    labels: np.ndarray,
    heights: np.ndarray,
    colour: np.ndarray | None,
    model: TableColour | None,
    params: GroupingParams,
    gap_px: float,
) -> np.ndarray:
    """(H, W) int32 labels 1..N: the pieces of `labels` (1..M, 0 = not an object) joined into
    objects where nothing says they are two (see the module's docstring); `gap_px`: pieces
    further apart than this many pixels are two objects."""
    count = int(labels.max())
    if count <= 1:
        return labels
    boxes = ndimage.find_objects(labels)
    reach = BRIDGE_REACH * gap_px  # a bridge of the object's colour may join pieces this far
    pairs = _near_pairs(boxes, reach, labels.shape)
    if not pairs:
        return labels
    mask = labels > 0
    grow = int(np.ceil(reach)) + BAND_PX + 2
    # the evidence is read between pieces (a pixel there is this near one of them: half a
    # bridge's longest way) and in the ring around each
    near = max(int(np.ceil((BRIDGE_DETOUR * reach + BAND_PX) / 2)), RING_PX) + 1
    around = cv2.dilate(as_u8(mask), np.ones((2 * near + 1, 2 * near + 1), np.uint8)) > 0
    evidence = pixel_evidence(heights, colour, model, params, mask, around & ~mask)
    distances = _Distances(labels, boxes, grow, reach)
    decisions = [(a, b, *_pair_decision(labels, a, b, boxes, evidence, params, gap_px,
                                        distances)) for a, b in pairs]  # fmt: skip
    groups = {i: {i} for i in range(count + 1)}  # each piece's group (shared sets)
    apart = {(a, b) for a, b, decision, *_ in decisions if decision == "two"}
    out = labels.copy()
    # the nearest pieces first, so a piece between two objects goes to the nearer; never join
    # two groups that hold a pair said to be two objects
    for a, b, _, bridge, box, _gap in sorted(
        (d for d in decisions if d[2] == "join"), key=lambda d: d[5]
    ):
        first, second = groups[a], groups[b]
        if first is second or any((min(x, y), max(x, y)) in apart
                                  for x in first for y in second):  # fmt: skip
            continue
        first |= second
        for piece in second:
            groups[piece] = first
        if bridge is not None:
            view = out[box]
            view[bridge] = a
    _absorb_crumbs(groups, decisions, labels, params.min_object_area
                   * (gap_px / params.join_gap) ** 2)  # fmt: skip
    merged = np.array([min(groups[i]) for i in range(count + 1)], np.int32)
    out = np.take(merged, out)
    present = np.zeros(count + 1, bool)
    present[np.unique(out)] = True
    present[0] = False
    renumber = np.zeros(count + 1, np.int32)
    renumber[present] = np.arange(1, int(present.sum()) + 1)
    return np.take(renumber, out)


def _absorb_crumbs(groups: dict[int, set[int]], decisions: list, labels: np.ndarray,
                   min_pixels: float) -> None:
    """Join each group of fewer than `min_pixels` pixels that has a larger group near it
    (not `far`) to the nearest such: a crumb beside an object (a cap, an edge, a strip of a
    side wall) is too small to be an object worth pushing and is usually a part of its
    neighbour; alone on the table it stays an object."""
    areas = np.bincount(labels.ravel())

    def area(group: set[int]) -> int:
        return int(sum(areas[i] for i in group))

    for a, b, decision, _, _, _gap in sorted(decisions, key=lambda d: d[5]):
        if decision == "far":
            continue
        first, second = groups[a], groups[b]
        if first is second:
            continue
        small, big = sorted((first, second), key=area)
        if area(small) >= min_pixels:
            continue
        big |= small
        for piece in small:
            groups[piece] = big


def _near_pairs(boxes: list, gap_px: float, shape: tuple[int, int]) -> list[tuple[int, int]]:
    """The pairs of pieces whose bounding boxes, `gap_px` wider, overlap."""
    grow = int(np.ceil(gap_px)) + 1
    spans = [
        None if box is None else (box[0].start - grow, box[0].stop + grow,
                                  box[1].start - grow, box[1].stop + grow)
        for box in boxes
    ]  # fmt: skip
    pairs = []
    for i, first in enumerate(spans):
        for j in range(i + 1, len(spans)):
            second = spans[j]
            if first is None or second is None:
                continue
            if first[0] < second[1] and second[0] < first[1] and first[2] < second[3] \
                    and second[2] < first[3]:
                pairs.append((i + 1, j + 1))
    return pairs


class _Distances:
    """Each piece's distance transform, once, in its box `grow` pixels wider (all a pair's
    decision reads); beyond that box a piece is further than `grow`. Pieces further apart
    than `reach` are decided far at once."""

    def __init__(self, labels: np.ndarray, boxes: list, grow: int, reach: float) -> None:
        self.labels, self.boxes, self.grow, self.reach = labels, boxes, grow, reach
        self._cache: dict[int, tuple[tuple[slice, slice], np.ndarray]] = {}
        self._points: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def to(self, label: int) -> tuple[tuple[slice, slice], np.ndarray]:
        """The piece's grown box and the distance (px) of each of its pixels to the piece."""
        if label not in self._cache:
            rows, cols = self.boxes[label - 1]
            height, width = self.labels.shape
            box = (slice(max(rows.start - self.grow, 0), min(rows.stop + self.grow, height)),
                   slice(max(cols.start - self.grow, 0), min(cols.stop + self.grow, width)))
            piece = self.labels[box] == label
            self._cache[label] = box, cv2.distanceTransform(as_u8(~piece), cv2.DIST_L2, 3)
        return self._cache[label]

    def gap(self, a: int, b: int) -> float:
        """The distance (px) from piece `a` to piece `b` (infinite beyond `grow`)."""
        box, near = self.to(a)
        rows, cols = self._pixels(b)
        inside = ((rows >= box[0].start) & (rows < box[0].stop) & (cols >= box[1].start)
                  & (cols < box[1].stop))  # fmt: skip
        if not inside.any():
            return float("inf")
        return float(near[rows[inside] - box[0].start, cols[inside] - box[1].start].min())

    def _pixels(self, label: int) -> tuple[np.ndarray, np.ndarray]:
        if label not in self._points:
            rows, cols = self.boxes[label - 1]
            r, c = np.nonzero(self.labels[rows, cols] == label)
            self._points[label] = (r + rows.start, c + cols.start)
        return self._points[label]

    @staticmethod
    def within(box: tuple[slice, slice], inner: tuple[slice, slice], near: np.ndarray
               ) -> np.ndarray:
        """`near` (over `inner`) over the larger `box`, infinite outside `inner`."""
        out = np.full((box[0].stop - box[0].start, box[1].stop - box[1].start), np.inf,
                      np.float32)  # fmt: skip
        r0, c0 = inner[0].start - box[0].start, inner[1].start - box[1].start
        out[r0:r0 + near.shape[0], c0:c0 + near.shape[1]] = near
        return out


def _pair_decision(
    labels: np.ndarray,
    a: int,
    b: int,
    boxes: list,
    evidence: PixelEvidence,
    params: GroupingParams,
    gap_px: float,
    distances: _Distances,
) -> tuple[str, np.ndarray | None, tuple[slice, slice], float]:
    """"join", "two" (a boundary between two objects), "table" (a gap of table between them:
    not one piece of one object beside another; they may still be parts of one, as a U's arms)
    or "far" for pieces `a` and `b`, the pixels between them that join them (their
    colour is the object's; None if none), the image box both are decided in and the gap
    between them (px)."""
    (box_a, near_a), (box_b, near_b) = distances.to(a), distances.to(b)
    box = (slice(min(box_a[0].start, box_b[0].start), max(box_a[0].stop, box_b[0].stop)),
           slice(min(box_a[1].start, box_b[1].start), max(box_a[1].stop, box_b[1].stop)))
    gap = distances.gap(a, b)
    if gap > distances.reach:
        return "far", None, box, gap  # (before any array of the pair's box is made)
    local = labels[box]
    in_a, in_b = local == a, local == b
    to_a, to_b = distances.within(box, box_a, near_a), distances.within(box, box_b, near_b)
    sides = ((labels, a, b), in_a, in_b, local, to_a, to_b, gap)
    if gap > TOUCH_PX:
        bridge = _bridge((labels, a, b), in_a, in_b, local, to_a, to_b, gap, evidence, box,
                         params)  # fmt: skip
        if bridge is not None:
            return "join", bridge, box, gap  # the object's colour runs from one to the other
        if gap > gap_px:
            return "far", None, box, gap
        between = (local == 0) & (to_a + to_b <= gap + 2.0)
        heights = evidence.heights[box][between]
        with np.errstate(invalid="ignore"):
            raised = ~(np.abs(heights) < params.plane_distance)  # side walls, no depth
        if raised.sum() < WALL_GAP_FRACTION * len(heights) or _valley(
            heights, in_a, in_b, to_a, to_b, gap, evidence.heights[box], params.split_step,
            2 * params.plane_distance,
        ):
            # table height between them and no bridge of the object's colour: apart; a narrow
            # gap, where their sides would also say two objects, keeps them apart even
            # through a piece between them (a side wall)
            near = gap <= 2 * BAND_PX
            if near and _boundary(*sides, evidence, box, params, gap_px) == "two":
                return "two", None, box, gap
            return "table", None, box, gap
    # touching, or apart only by side walls or pixels without depth: a boundary
    return _boundary(*sides, evidence, box, params, gap_px), None, box, gap


def _valley(between: np.ndarray, in_a: np.ndarray, in_b: np.ndarray, to_a: np.ndarray,
            to_b: np.ndarray, gap: float, heights: np.ndarray, step: float, dip: float) -> bool:
    """Whether the side walls seen between two pieces (heights `between`, NaN: no depth) go
    down between them, as two objects' do: both sides of about one height (within `step`),
    or the walls more than `dip` below the lower side. The wall of a step between two parts
    of one object rises from its lower part to its higher one."""
    low = between[np.isfinite(between)]
    za = heights[in_a & (to_b <= gap + STEP_PX)]
    zb = heights[in_b & (to_a <= gap + STEP_PX)]
    za, zb = za[np.isfinite(za)], zb[np.isfinite(zb)]
    if len(low) == 0 or len(za) == 0 or len(zb) == 0:
        return False
    lower, upper = sorted((float(np.median(za)), float(np.median(zb))))
    if upper - lower <= step:
        return True  # walls between two sides of one height: they go down between them
    return float(np.percentile(low, 10)) < lower - dip


def _boundary(pieces: tuple[np.ndarray, int, int], in_a: np.ndarray, in_b: np.ndarray,
              local: np.ndarray, to_a: np.ndarray, to_b: np.ndarray, gap: float,
              evidence: PixelEvidence, box: tuple[slice, slice], params: GroupingParams,
              gap_px: float) -> str:
    """"two" where the boundary between two pieces says two objects (a depth step, both
    resting on the table, a change of colour, and not a handle); else "join". `pieces`: the
    labels, and the two pieces' labels."""
    labels, a, b = pieces
    heights = evidence.heights[box]
    for piece in (in_a, in_b):
        z = heights[piece]
        z = z[np.isfinite(z)]
        if len(z) == 0 or float(np.median(z)) < 2 * params.min_height:
            return "join"  # a piece only colour sees (a strap, a part depth sees as table)
    if _step(in_a, in_b, to_a, to_b, gap, evidence, box) <= params.split_step:
        return "join"  # no step in depth along the boundary
    table = evidence.table[box]
    if not (_rests(in_a, local, table, params) and _rests(in_b, local, table, params)):
        return "join"  # one side lies on the other, not on the table
    cues = evidence.cues
    if cues is not None:
        band_a, band_b = in_a & (to_b <= gap + BAND_PX), in_b & (to_a <= gap + BAND_PX)
        # beside the boundary and over the whole pieces: either tells two paints apart
        beside = cues.paint(band_a, box).distance(cues.paint(band_b, box))
        whole = cues.piece_paint(a, labels).distance(cues.piece_paint(b, labels))
        if max(beside, whole) <= params.colour_split:
            return "join"  # one colour across the step: one object's parts
    if _handle(in_a, in_b, to_a, to_b, gap, params.handle_width * gap_px / params.join_gap):
        return "join"  # a thin part that meets the other end-on: its handle
    return "two"


def _step(in_a: np.ndarray, in_b: np.ndarray, to_a: np.ndarray, to_b: np.ndarray, gap: float,
          evidence: PixelEvidence, box: tuple[slice, slice]) -> float:
    """The depth step between two pieces along their boundary (m): the median of the depth
    ranges around its pixels, or, where the pieces do not quite touch (a side wall between
    them), the difference of the median heights beside it, whichever is larger."""
    side_a, side_b = in_a & (to_b <= gap + STEP_PX), in_b & (to_a <= gap + STEP_PX)
    steps = evidence.steps[box][side_a | side_b]
    step = float(np.median(steps)) if len(steps) else 0.0
    heights = evidence.heights[box]
    za, zb = heights[side_a], heights[side_b]
    za, zb = za[np.isfinite(za)], zb[np.isfinite(zb)]
    if len(za) and len(zb):
        step = max(step, abs(float(np.median(za)) - float(np.median(zb))))
    return step


def _handle(in_a: np.ndarray, in_b: np.ndarray, to_a: np.ndarray, to_b: np.ndarray,
            gap: float, handle_px: float) -> bool:
    """Whether the narrower of two touching pieces is a handle of the other: at most
    `handle_px` wide, `HANDLE_LENGTH` times as long, and meeting the other end-on (along no
    more of its edge than `END_ON` times its width; a thin object lying along another meets
    it along its side)."""
    widths = [2.0 * float(cv2.distanceTransform(as_u8(p), cv2.DIST_L2, 3).max())
              for p in (in_a, in_b)]  # fmt: skip
    thin, other_to, width = (in_a, to_b, widths[0]) if widths[0] <= widths[1] else \
        (in_b, to_a, widths[1])
    if width > handle_px or gap > TOUCH_PX + BAND_PX:
        return False
    if thin.sum() < HANDLE_LENGTH * width * width:  # a handle is long: a small piece is not
        return False
    meeting = int((thin & (other_to <= gap + 0.5)).sum())  # its pixels along the boundary
    return meeting <= END_ON * width


def _bridge(pieces: tuple[np.ndarray, int, int], in_a: np.ndarray, in_b: np.ndarray,
            local: np.ndarray, to_a: np.ndarray, to_b: np.ndarray, gap: float,
            evidence: PixelEvidence, box: tuple[slice, slice], params: GroupingParams
            ) -> np.ndarray | None:
    """The pixels of a colour unlike the table's (not a shadow on it, or a piece's own), none
    an object's,
    that connect `in_a` to `in_b` (8-connected, near the shortest way between them: a handle
    or a jaw that depth sees as table), or None: no such way, or a depth-only frame.
    `pieces`: the labels, and the two pieces' labels."""
    labels, a, b = pieces
    cues = evidence.cues
    if evidence.unlike is None or cues is None:
        return None
    near = to_a + to_b <= BRIDGE_DETOUR * gap + BAND_PX
    passable = (local == 0) & near & evidence.unlike[box]
    if not passable.any() or _connects(passable, in_a, in_b) is None:
        return None  # (the cheap test first: most pairs have no way at all)
    # a shadow on the table is unlike its colour model (darker, less saturated) but keeps its
    # chromaticity: a bridge does not, or has a piece's own colour (a dark part on a grey
    # table has the table's chromaticity too)
    rows, cols = np.nonzero(passable)
    keep = ~cues.like(rows, cols, box, evidence.table_paint, params.colour_split,
                      brightness=False)  # fmt: skip
    for piece in (a, b):
        keep |= cues.like(rows, cols, box, cues.piece_paint(piece, labels), params.colour_split)
    passable[rows[~keep], cols[~keep]] = False
    if not passable.any():
        return None
    joined = _connects(passable, in_a, in_b)
    return None if joined is None else passable & joined


def _connects(passable: np.ndarray, in_a: np.ndarray, in_b: np.ndarray) -> np.ndarray | None:
    """The pixels connected to `in_a` through `passable` (8-connected), if `in_b` is among
    them; else None."""
    _, joined = cv2.connectedComponents(as_u8(passable | in_a | in_b), connectivity=8)
    a_parts = np.unique(joined[in_a])
    if not np.isin(joined[in_b], a_parts).any():
        return None
    return np.isin(joined, a_parts)


def _rests(piece: np.ndarray, local: np.ndarray, table: np.ndarray,
           params: GroupingParams) -> bool:
    """Whether `piece` has its own edge on the table: of the ring `RING_PX` around it, the
    table is at least `rest_fraction` of what is table or another piece (side walls and
    pixels without depth say nothing)."""
    ring = (cv2.dilate(as_u8(piece), SQUARE3, iterations=RING_PX) > 0) & ~piece
    on_table = int(table[ring].sum())
    others = int((local[ring] > 0).sum())
    return on_table > 0 and on_table >= params.rest_fraction * (on_table + others)
