"""One RGB-D frame to every object on the table, each with its top-down mask, image mask and
table pose (paper §5.4).

depth -> points (camera) -> world -> table plane (`table_plane`) -> table frame -> workspace
crop -> points above the table -> instances -> orthographic projection at the simulator's
metres-per-pixel (`grid`) -> cleaned mask (holes, specks, the parts of one object joined) ->
pose (`pose`); the object to push is chosen among them (`choice`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from calibration.choice import TableObjects
from calibration.grid import bridge_parts, cell_counts, clean, flat_cells, rasterise
from calibration.grouping import group_pieces
from calibration.joining import BRIDGE_CELLS, JOIN_MAX_GAP_M
from calibration.objects import Perception
from calibration.pointcloud import check_depth, dense_planes, percentile
from calibration.pose import cells_pose
from calibration.segmentation import (
    COLOUR_SAMPLE_STRIDE,
    MIN_SEED_PX,
    SQUARE5,
    TableColour,
    as_u8,
    object_pixels,
    object_region,
    split_instances,
)
from calibration.table_plane import fit_table
from hardware.errors import InvalidInputError
from hardware.types import Intrinsics
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL

#: The segmentation works in the image rectangle around what rises above the table, this
#: much wider (px); that rectangle is found from every `COARSE_STRIDE`-th pixel.
REGION_MARGIN_PX = 12
COARSE_STRIDE = 2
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
    #: Pieces further apart than this are separate objects; nearer ones are one unless the
    #: frame shows two (`calibration.grouping`).
    join_gap: float = JOIN_MAX_GAP_M
    #: Colour: a pixel whose chroma is this many sigma from the table's is not table; colour
    #: adds such pixels up to `colour_grow_px` pixels from what depth found.
    colour_sigma: float = 16.0
    colour_grow_px: int = 2
    #: Touching objects are split where depth steps by more than this between them (and both
    #: rest on the table, and colour differs across the step where the frame has colour).
    split_step: float = 0.012
    #: The pieces' seeds: pixels whose 3x3 neighbourhood's depth varies less than this.
    core_step: float = 0.006
    #: A piece rests on the table when this fraction of the ring around it shows the table.
    rest_fraction: float = 0.25
    #: Two sides of a step differ in colour beyond this chromaticity distance (x 100).
    colour_split: float = 8.0
    #: A touching piece at most this wide that meets the other end-on is its handle (m).
    handle_width: float = 0.03
    #: A piece smaller than this (m²) beside a larger object is a part of it (a cap, an edge).
    min_object_area: float = 4e-4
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
        T_world_table, inlier_fraction = fit_table(depth, intrinsics, T_world_camera,
                                                   config.workspace, config.plane_distance)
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
    distance = _objects_distance(depth[region], pixels)
    min_pixels = max(4, int(config.min_area * intrinsics.fx * intrinsics.fy / distance**2))
    pieces = split_instances(pixels, z, crop, config, min_pixels)
    gap_px = config.join_gap * intrinsics.fx / distance
    crop_labels = group_pieces(pieces, z, crop, model, config, gap_px)
    cells = np.full(z.size, -1, np.int32)
    inside = np.flatnonzero(in_box)
    cells[inside] = flat_cells(x.ravel()[inside], y.ravel()[inside], config.size,
                               config.metres_per_pixel, config.centre)
    frame = _FramePoints(z.ravel(), cells, cell_counts(cells, config.size), region, config,
                         T_world_table)
    objects: list[Perception] = []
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
    if not objects:
        raise _nothing_there(config)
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


def _nothing_there(config: PerceptionConfig) -> InvalidInputError:
    return InvalidInputError(
        f"no object on the table in the workspace (nothing rises {config.min_height * 1000:.0f}"
        f" mm above it over {config.min_area * 1e4:.0f} cm^2)"
    )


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


def _objects_distance(depth: np.ndarray, pixels: np.ndarray) -> float:
    """The objects' median distance from the camera (m; 1 m if no pixel has depth)."""
    returns = depth[pixels]
    returns = returns[np.isfinite(returns) & (returns > 0)]  # no-return pixels are kept too
    return percentile(returns, 50) if len(returns) else 1.0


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
    cleaned = clean(rasterise(rows - r0, cols - c0, frame.seen[box]), config.min_area,
                    config.metres_per_pixel)
    if cleaned is None:
        return None
    cleaned = bridge_parts(cleaned, BRIDGE_CELLS)  # pieces joined as one: one outline
    mask = np.zeros((config.size, config.size), np.uint8)
    mask[box] = cleaned
    rows, cols = np.nonzero(cleaned)
    pose, extent = cells_pose(rows + r0, cols + c0, config.size, config.metres_per_pixel,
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
