"""One RGB-D frame to the object's top-down mask, image mask and table pose (paper §5.4).

depth -> points (camera) -> world -> table plane (RANSAC, not assumed at z = 0) -> table frame
-> workspace crop -> points above the table -> orthographic projection at the simulator's
metres-per-pixel -> cleaned mask (holes, specks, the parts of one object joined) -> pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage

from calibration.pointcloud import (
    check_depth,
    dense_planes,
    dense_points,
    fit_plane,
    percentile,
    table_frame,
)
from calibration.segmentation import (
    COLOUR_SAMPLE_STRIDE,
    MIN_SEED_PX,
    SQUARE5,
    TableColour,
    as_u8,
    fill_holes,
    object_pixels,
    object_region,
    split_instances,
)
from hardware.errors import InvalidInputError, NoObjectThereError, SeveralObjectsError
from hardware.types import Intrinsics
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL, pixel_to_world

#: The table plane is fitted on every 4th pixel in each direction.
PLANE_STRIDE = 4
#: The segmentation works in the image rectangle around what rises above the table, this
#: much wider (px); that rectangle is found from every `COARSE_STRIDE`-th pixel.
REGION_MARGIN_PX = 12
COARSE_STRIDE = 2
#: A pick must fall within this distance of an object's top-down mask (m).
PICK_TOLERANCE_M = 0.03
#: The object's height is this percentile of its points' heights (flying pixels above it).
TOP_PERCENTILE = 99


@dataclass(frozen=True)
class PerceptionConfig:
    """Where to look and what counts as the object (metres, table frame)."""

    #: (x_min, x_max, y_min, y_max) in the table frame; must fit the 224-pixel mask.
    workspace: tuple[float, float, float, float] = (-0.3, 0.3, -0.3, 0.3)
    #: Points higher than this above the table plane are the object's (about 3 sigma of a
    #: structured-light camera's depth noise at 0.7 m).
    min_height: float = 0.0025
    max_height: float = 0.30
    #: Image mask: pixels on a ramp steeper than this per pixel, below `wall_fraction` of the
    #: local top, are side walls and mixed edge pixels, not the object's silhouette from above.
    wall_step: float = 0.004
    wall_fraction: float = 0.8
    plane_distance: float = 0.004
    #: Pieces smaller than `join_max_area` (m²) closer than this to a larger object are part of
    #: it (thin handles break up in depth).
    join_gap: float = 0.025
    join_max_area: float = 6e-4
    #: Colour: a pixel whose chroma is this many sigma from the table's is not table; colour
    #: adds such pixels up to `colour_grow_px` pixels from what depth found.
    colour_sigma: float = 16.0
    colour_grow_px: int = 2
    #: Touching objects are split where depth steps by more than this between them.
    split_step: float = 0.012
    #: Blobs smaller than this are noise (m^2): 1 cm^2.
    min_area: float = 1e-4
    metres_per_pixel: float = METRES_PER_PIXEL
    size: int = MASK_SIZE

    def __post_init__(self) -> None:
        if not (0 < self.min_height < self.max_height <= 2.0):
            raise InvalidInputError(
                f"heights: needs 0 < min_height ({self.min_height}) < max_height "
                f"({self.max_height}) <= 2 m"
            )
        x0, x1, y0, y1 = self.workspace
        if not (x0 < x1 and y0 < y1) or not all(math.isfinite(v) for v in self.workspace):
            raise InvalidInputError(
                f"workspace {self.workspace}: needs x_min < x_max, y_min < y_max"
            )
        side = self.size * self.metres_per_pixel
        if x1 - x0 > side or y1 - y0 > side:
            raise InvalidInputError(
                f"workspace {x1 - x0:.3f} x {y1 - y0:.3f} m does not fit the {side:.3f} m mask"
            )

    @property
    def centre(self) -> tuple[float, float]:
        x0, x1, y0, y1 = self.workspace
        return ((x0 + x1) / 2, (y0 + y1) / 2)


@dataclass(eq=False)
class Perception:
    """What one frame shows: the object's masks and pose, and the table they are measured on."""

    mask_topdown: np.ndarray  # (size, size) uint8 0/1, row 0 = +y edge, centred on `centre`
    mask_image: np.ndarray  # (H, W) uint8 0/255, the object's pixels in the camera image
    pose: np.ndarray  # (x, y, θ) of the mask centroid and principal axis, table frame
    area_m2: float
    extent_m: tuple[float, float]  # length, width along / across the principal axis
    height_m: float  # the object's top above the table plane (99th percentile of its points)
    T_world_table: np.ndarray
    centre: tuple[float, float]
    metres_per_pixel: float
    stats: dict[str, float] = field(default_factory=dict)
    workspace: tuple[float, float, float, float] | None = None
    #: Its place among the frame's objects (0 = the largest), and the others (once chosen).
    index: int = 0
    others: list[Perception] = field(default_factory=list, repr=False)

    def distance_to(self, xy: tuple[float, float]) -> float:
        """From the table point `xy` to the nearest cell of the top-down mask (0 inside; m)."""
        rows, cols = np.nonzero(self.mask_topdown)
        cells = pixel_to_world(np.stack([rows, cols], 1), self.metres_per_pixel,
                               self.mask_topdown.shape[0], self.centre)  # fmt: skip
        gaps = np.linalg.norm(cells - np.asarray(xy, dtype=float), axis=1)
        return max(0.0, float(gaps.min()) - self.metres_per_pixel / 2)

    def is_whole(self) -> bool:
        """Wholly in the camera's view and the workspace."""
        try:
            self.check_whole()
        except InvalidInputError:
            return False
        return True

    def check_whole(self) -> None:
        """Refuse an object cut off by the camera's view or the workspace (a wrong pose)."""
        image = self.mask_image
        border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
        if border.any():
            raise InvalidInputError(
                "the object is cut off by the edge of the camera's view: move the camera or the "
                "object"
            )
        if self.workspace is not None and _touches_edge(self.mask_topdown, self.workspace,
                                                        self.metres_per_pixel, self.centre):
            raise InvalidInputError(
                "the object touches the workspace edge: move it inward or widen the workspace"
            )

    def summary(self) -> dict:
        x, y, th = (float(v) for v in self.pose)
        return {
            "pose": {"x_m": x, "y_m": y, "theta_deg": math.degrees(th)},
            "area_m2": self.area_m2,
            "extent_m": {"length": self.extent_m[0], "width": self.extent_m[1]},
            "height_m": self.height_m,
            "mask": {
                "size": int(self.mask_topdown.shape[0]),
                "metres_per_pixel": self.metres_per_pixel,
                "centre_m": list(self.centre),
                "pixels": int(self.mask_topdown.sum()),
            },
            "image_mask_pixels": int((self.mask_image > 0).sum()),
            "T_world_table": self.T_world_table.tolist(),
            "table_height_m": float(self.T_world_table[2, 3]),
            **self.stats,
        }


def perceive_objects(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_world_camera: np.ndarray,
    config: PerceptionConfig = PerceptionConfig(),
    T_world_table: np.ndarray | None = None,
    colour: np.ndarray | None = None,
) -> TableObjects:
    """Every object on the table in one RGB-D frame, largest first (pass `T_world_table` to
    skip the plane fit; `colour`, the registered (H, W, 3) RGB image, is optional)."""
    depth = check_depth(depth, intrinsics)
    if not np.all(np.isfinite(T_world_camera)) or T_world_camera.shape != (4, 4):
        raise InvalidInputError("the camera pose must be a finite 4x4 matrix")
    if colour is not None and colour.shape[:2] != depth.shape:
        raise InvalidInputError(
            f"the colour image is {colour.shape[1]}x{colour.shape[0]}, the depth "
            f"{depth.shape[1]}x{depth.shape[0]}: they must be registered to each other"
        )
    inlier_fraction = float("nan")
    if T_world_table is None:
        T_world_table, inlier_fraction = _fit_table(depth, intrinsics, T_world_camera, config)
    T_table_camera = np.linalg.inv(T_world_table) @ T_world_camera
    region, model = _first_look(depth, colour, intrinsics, T_table_camera, config)
    # every pixel, in the region only
    x, y, z = dense_planes(depth, intrinsics, T_table_camera, window=region)
    with np.errstate(invalid="ignore"):
        in_box = _in_workspace(x, y, z, config)
    # a pixel without depth is in the workspace when its neighbours are
    near_box = cv2.dilate(as_u8(in_box), SQUARE5) > 0
    in_view = in_box | (near_box & ~np.isfinite(z))
    crop = colour[region] if colour is not None else None
    pixels = object_pixels(z, in_view, crop, model, config)
    min_pixels = _image_min_pixels(depth[region], pixels, intrinsics, config.min_area)
    crop_labels = split_instances(pixels, z, crop, config, min_pixels)
    cells = np.full(z.size, -1, np.int32)
    inside = np.flatnonzero(in_box)
    cells[inside] = _flat_cells(x.ravel()[inside], y.ravel()[inside], config)
    frame = _FramePoints(z.ravel(), cells, _counts(cells, config), region, config, T_world_table)
    objects: list[Perception] = []
    pixels_of: dict[int, np.ndarray] = {}  # each object's pixels (`frame.pixel_index`)
    r0, c0 = region[0].start, region[1].start
    for label, box in enumerate(ndimage.find_objects(crop_labels), start=1):
        if box is None:
            continue
        where = (slice(r0 + box[0].start, r0 + box[0].stop),
                 slice(c0 + box[1].start, c0 + box[1].stop))  # fmt: skip
        pixels = crop_labels[box] == label
        mask_image = np.zeros(depth.shape, np.uint8)
        mask_image[where] = pixels * np.uint8(255)
        index = frame.pixel_index(pixels, where)
        found = _one_object(index, mask_image, frame)
        if found is not None:
            found.stats["plane_inlier_fraction"] = inlier_fraction
            objects.append(found)
            pixels_of[id(found)] = index
    if not objects:
        raise _nothing_there(config)
    objects = _join_parts(objects, pixels_of, frame)
    objects.sort(key=lambda o: -o.area_m2)
    for index, found in enumerate(objects):
        found.index = index
    return TableObjects(objects, T_world_table, model is not None)


def perceive(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    T_world_camera: np.ndarray,
    config: PerceptionConfig = PerceptionConfig(),
    T_world_table: np.ndarray | None = None,
    colour: np.ndarray | None = None,
    pick: tuple[float, float] | None = None,
    largest: bool = False,
) -> Perception:
    """The one object to push: the only one on the table, the one at `pick` (x, y in the table
    frame), or the `largest`; several objects and no choice is refused in one line listing them.
    The chosen object must be wholly in view (its pose would be wrong otherwise)."""
    table = perceive_objects(depth, intrinsics, T_world_camera, config, T_world_table, colour)
    return table.choose(pick, largest)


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
        choice to make). The others are kept with it (`others`)."""
        whole = [o for o in self.objects if o.is_whole()]
        if pick is not None:
            chosen = self.at(pick, tolerance)
        elif largest:
            chosen = (whole or self.objects)[0]
        elif len(whole) <= 1:  # none whole: the largest's cut is refused (look elsewhere)
            chosen = (whole or self.objects)[0]
        else:
            raise SeveralObjectsError(
                f"{len(self.objects)} objects on the table: {self.listing()}; choose one "
                "(--pick X,Y in the table frame, or --largest)"
            )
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


def _nothing_there(config: PerceptionConfig) -> InvalidInputError:
    return InvalidInputError(
        f"no object on the table in the workspace (nothing rises {config.min_height * 1000:.0f}"
        f" mm above it over {config.min_area * 1e4:.0f} cm^2)"
    )


def _fit_table(
    depth: np.ndarray, intrinsics: Intrinsics, T_world_camera: np.ndarray, config: PerceptionConfig
) -> tuple[np.ndarray, float]:
    x0, x1, y0, y1 = config.workspace
    sample = dense_points(depth, intrinsics, T_world_camera, PLANE_STRIDE).reshape(-1, 3)
    in_box = (
        (sample[:, 0] >= x0) & (sample[:, 0] <= x1) & (sample[:, 1] >= y0) & (sample[:, 1] <= y1)
    )
    if in_box.sum() < 100:
        raise InvalidInputError(
            f"the workspace {config.workspace} holds {int(in_box.sum())} sampled depth points: "
            "is the camera pose right?"
        )
    normal, offset, inlier_fraction = fit_plane(sample[in_box], config.plane_distance)
    _check_table(normal, offset, T_world_camera)
    return table_frame(normal, offset), inlier_fraction


def _in_workspace(x: np.ndarray, y: np.ndarray, z: np.ndarray, config: PerceptionConfig
                  ) -> np.ndarray:
    x0, x1, y0, y1 = config.workspace
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1) & (z < config.max_height)


def _first_look(
    depth: np.ndarray,
    colour: np.ndarray | None,
    intrinsics: Intrinsics,
    T_table_camera: np.ndarray,
    config: PerceptionConfig,
) -> tuple[tuple[slice, slice], TableColour | None]:
    """From every `COARSE_STRIDE`-th pixel: the image rectangle the objects are in (what rises
    above the table, `REGION_MARGIN_PX` wider) and the table's colour model (None without
    colour); nothing rising above the table is refused."""
    x, y, z = dense_planes(depth, intrinsics, T_table_camera, COARSE_STRIDE)
    with np.errstate(invalid="ignore"):
        in_box = _in_workspace(x, y, z, config)
        high = in_box & (z > config.min_height)
        model = None
        if colour is not None:
            table = in_box & (np.abs(z) < config.plane_distance / 2)
            step = COLOUR_SAMPLE_STRIDE // COARSE_STRIDE
            model = TableColour.fit(colour, table[::step, ::step])
    coarse = object_region(
        high, -(-MIN_SEED_PX // COARSE_STRIDE**2), -(-REGION_MARGIN_PX // COARSE_STRIDE)
    )
    if coarse is None:
        raise _nothing_there(config)
    rows, cols = (
        slice(part.start * COARSE_STRIDE, min(part.stop * COARSE_STRIDE, length))
        for part, length in zip(coarse, depth.shape, strict=True)
    )
    return (rows, cols), model


def _image_min_pixels(depth: np.ndarray, pixels: np.ndarray, intrinsics: Intrinsics,
                      area: float) -> int:
    """About how many image pixels `area` (m²) covers at the objects' distance."""
    returns = depth[pixels]
    returns = returns[np.isfinite(returns) & (returns > 0)]  # no-return pixels are kept too
    distance = percentile(returns, 50) if len(returns) else 1.0
    return max(4, int(area / (distance / intrinsics.fx) / (distance / intrinsics.fy)))


@dataclass(frozen=True)
class _FramePoints:
    """The heights above the table and top-down cells (-1: outside the workspace) of the pixels
    in `region`, the image rectangle the objects were looked for in, and the points seen per
    cell."""

    heights: np.ndarray  # (pixels in region,) above the table
    cells: np.ndarray  # (pixels in region,)
    seen: np.ndarray  # (size, size)
    region: tuple[slice, slice]
    config: PerceptionConfig
    T_world_table: np.ndarray

    def pixel_index(self, mask: np.ndarray, where: tuple[slice, slice]) -> np.ndarray:
        """The flat indices, in `region`, of a mask over the image rectangle `where` (inside
        `region`)."""
        rows, cols = np.nonzero(mask)
        width = self.region[1].stop - self.region[1].start
        r0, c0 = where[0].start - self.region[0].start, where[1].start - self.region[1].start
        return (rows + r0) * width + cols + c0


def _one_object(index: np.ndarray, mask_image: np.ndarray, frame: _FramePoints
                ) -> Perception | None:
    """One instance's masks and pose from its image pixels (`index` in `frame.region`, and
    `mask_image`, the same as an image); None for a speck."""
    config = frame.config
    index = index[frame.cells[index] >= 0]
    if len(index) == 0:
        return None
    cells = frame.cells[index]
    # the object's own box of the grid (3 cells wider): a tenth of the work
    rows, cols = np.divmod(cells, config.size)
    r0, c0 = max(int(rows.min()) - 3, 0), max(int(cols.min()) - 3, 0)
    box = (slice(r0, min(int(rows.max()) + 4, config.size)),
           slice(c0, min(int(cols.max()) + 4, config.size)))  # fmt: skip
    cleaned = _clean(_rasterise(rows - r0, cols - c0, frame.seen[box]), config)
    if cleaned is None:
        return None
    mask = np.zeros((config.size, config.size), np.uint8)
    mask[box] = cleaned
    rows, cols = np.nonzero(cleaned)
    pose, extent = _cells_pose(rows + r0, cols + c0, config.size, config.metres_per_pixel,
                               config.centre)  # fmt: skip
    z = frame.heights[index]
    above = z > config.min_height
    return Perception(
        mask_topdown=mask,
        mask_image=mask_image,
        pose=pose,
        area_m2=float(len(rows) * config.metres_per_pixel**2),
        extent_m=extent,
        height_m=percentile(z[above] if above.any() else z, TOP_PERCENTILE),
        T_world_table=frame.T_world_table,
        centre=config.centre,
        metres_per_pixel=config.metres_per_pixel,
        stats={"object_points": int(len(index))},
        workspace=config.workspace,
    )


def _join_parts(
    objects: list[Perception], pixels_of: dict[int, np.ndarray], frame: _FramePoints
) -> list[Perception]:
    """Join the pieces that lie within `join_gap` of a larger object (a handle that depth broke
    off), largest first; the rest are objects of their own. `pixels_of`: each object's pixels
    by `id`."""
    config = frame.config
    gap_px = config.join_gap / config.metres_per_pixel
    objects = sorted(objects, key=lambda o: -o.area_m2)
    kept: list[Perception] = []
    for piece in objects:
        host = None
        small = piece.area_m2 < config.join_max_area  # else an object of its own
        for position, big in enumerate(kept if small else []):
            if big.area_m2 > piece.area_m2 and _gap_px(big, piece) <= gap_px:
                host = position
                break
        if host is None:
            kept.append(piece)
            continue
        index = np.concatenate([pixels_of[id(kept[host])], pixels_of[id(piece)]])
        whole = _one_object(index, kept[host].mask_image | piece.mask_image, frame)
        if whole is not None:
            whole.stats = {**kept[host].stats, **whole.stats}
            pixels_of[id(whole)] = index
            kept[host] = whole
    return kept


def _gap_px(big: Perception, piece: Perception) -> float:
    """The distance (top-down cells) from `piece` to `big`, in the box around both (where the
    distance transform is the same as on the whole grid, and a tenth of the work)."""
    x, y, w, h = cv2.boundingRect(big.mask_topdown | piece.mask_topdown)
    box = (slice(y, y + h), slice(x, x + w))
    distance = cv2.distanceTransform(1 - big.mask_topdown[box], cv2.DIST_L2, 5)
    return float(distance[piece.mask_topdown[box] > 0].min())


#: The table may tilt this much from the world's horizontal (the world is the robot's base).
MAX_TABLE_TILT_DEG = 20.0


def _check_table(normal: np.ndarray, offset: float, T_world_camera: np.ndarray) -> None:
    """Refuse a plane that cannot be the table under this camera (a wrong or inverted pose)."""
    tilt = math.degrees(math.acos(min(1.0, abs(float(normal[2])))))
    if tilt > MAX_TABLE_TILT_DEG:
        raise InvalidInputError(
            f"the dominant plane is tilted {tilt:.0f}° from the world's horizontal: is the camera "
            "pose T_world_camera (not its inverse), with the world's z up?"
        )
    if float(normal @ T_world_camera[:3, 3]) + offset <= 0:
        raise InvalidInputError(
            "the camera is below the table plane: is the camera pose T_world_camera, not its "
            "inverse?"
        )


def _flat_cells(x: np.ndarray, y: np.ndarray, config: PerceptionConfig) -> np.ndarray:
    """row * size + col of each point's (x, y) mask cell; -1 outside the mask."""
    cx, cy = config.centre
    half, scale = config.size / 2.0, 1.0 / config.metres_per_pixel
    col = np.floor((x - np.float32(cx)) * np.float32(scale) + np.float32(half)).astype(np.int32)
    row = np.floor((np.float32(cy) - y) * np.float32(scale) + np.float32(half)).astype(np.int32)
    ok = (col >= 0) & (col < config.size) & (row >= 0) & (row < config.size)
    row *= config.size
    row += col
    row[~ok] = -1
    return row


def _counts(flat: np.ndarray, config: PerceptionConfig) -> np.ndarray:
    n = config.size * config.size
    return np.bincount(flat[flat >= 0], minlength=n).reshape(config.size, config.size)


def _rasterise(rows: np.ndarray, cols: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """The object's cells in a box of the grid, from its points' cells (`rows`, `cols` in the
    box) and the points `seen` in each of the box's cells. A cell is the object's when most of
    the points seen in it are (an unbiased edge: a cell the object only grazes is mostly
    table); a cell without table points (occluded) counts as soon as it has object points."""
    height, width = seen.shape
    on_object = np.bincount(rows * width + cols, minlength=height * width).reshape(seen.shape)
    return as_u8((on_object > 0) & (2 * on_object >= seen))


_CROSS3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


def _clean(raw: np.ndarray, config: PerceptionConfig) -> np.ndarray | None:
    """One object's top-down cells: small gaps closed, its largest part and the parts near it
    (specks dropped), holes filled (the pushed outline is the outer one); None for a speck."""
    closed = cv2.morphologyEx(raw, cv2.MORPH_CLOSE, _CROSS3)
    count, labels = cv2.connectedComponents(closed, connectivity=8)  # (with stats: 2x slower)
    blobs = np.bincount(labels.ravel(), minlength=count) >= (
        config.min_area / config.metres_per_pixel**2
    )
    blobs[0] = False
    if not blobs.any():
        return None
    body = np.take(blobs.astype(np.uint8), labels)
    body = cv2.morphologyEx(body, cv2.MORPH_CLOSE, _CROSS3)
    return fill_holes(body > 0).astype(np.uint8)


def _touches_edge(
    mask: np.ndarray,
    workspace: tuple[float, float, float, float],
    metres_per_pixel: float,
    centre: tuple[float, float],
) -> bool:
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


def mask_pose(
    mask: np.ndarray, metres_per_pixel: float, centre: tuple[float, float]
) -> tuple[np.ndarray, tuple[float, float]]:
    """Centroid and principal-axis angle θ in [-90°, 90°) of a top-down mask, and its extent."""
    rows, cols = np.nonzero(mask)
    return _cells_pose(rows, cols, mask.shape[0], metres_per_pixel, centre)


def _cells_pose(
    rows: np.ndarray, cols: np.ndarray, size: int, metres_per_pixel: float,
    centre: tuple[float, float],
) -> tuple[np.ndarray, tuple[float, float]]:
    """`mask_pose` of the cells (`rows`, `cols`) of a `size`-cell mask."""
    x, y = pixel_to_world(np.stack([rows, cols], 1), metres_per_pixel, size, centre).T
    mean = np.array([x.mean(), y.mean()])
    dx, dy = x - mean[0], y - mean[1]
    if len(x) > 1:
        cov = np.array([[dx @ dx, dx @ dy], [dx @ dy, dy @ dy]]) / (len(x) - 1)
    else:
        cov = np.eye(2)
    values, vectors = np.linalg.eigh(cov)
    axis = vectors[:, int(np.argmax(values))]
    theta = math.atan2(axis[1], axis[0])
    theta = (theta + math.pi / 2) % math.pi - math.pi / 2
    c, s = math.cos(theta), math.sin(theta)
    along, across = dx * c + dy * s, dy * c - dx * s
    extent = (
        float(np.ptp(along) + metres_per_pixel),
        float(np.ptp(across) + metres_per_pixel),
    )
    return np.array([mean[0], mean[1], theta]), extent
