"""Training tuples of §5.1, streamed from SimPush shards: 12 priors + 18 tests on one object.

A tuple is 30 pushes drawn from one shard (one shape, one configuration, one initial pose), shown
in a crop frame turned by a random angle; mask, pusher points and outcomes turn together. Shards
are read a few at a time into a shuffle buffer, so memory holds a bounded number of tuples.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from calibration.outline import mask_contour
from hardware.errors import InvalidInputError
from pushbot.model.representation import (
    RepresentationConfig,
    centroid_displacement,
    crop_mask,
    mask_centroid,
    rotate_vectors,
    to_crop_frame,
)
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.errors import DatasetError
from sim_backend.shards import read_manifest, unpack_mask

PRIORS = 12
PUSHES_PER_TUPLE = 30
TUPLES_PER_CONFIG = 50
SPLITS = ("train", "test", "all")
#: Shards whose (shape, config) hash falls in this fraction are held out of training for the
#: validation curve (seen shapes, unseen property configurations).
VALIDATION_FRACTION = 0.1
_READ_COLUMNS = [
    "shape", "split", "config", "pusher_start_x", "pusher_start_y", "pusher_end_x",
    "pusher_end_y", "pose_before_x", "pose_before_y", "pose_before_theta", "dx", "dy", "dtheta",
    "mass", "com_x", "com_y", "inertia_ratio", "contact_friction", "surface_friction", "mask",
]  # fmt: skip


@dataclass
class PushTuple:
    """Pushes on one object at one pose, crop frame (metres, radians).

    ``outcomes`` (n, 3): how the mask centroid moves, dx, dy in the crop frame's axes, and dθ.
    ``properties`` (8,): the privileged vector of NaiveCNN (the polygon's reference point and the
    CoM in the crop frame / half side (2 + 2), μ_s, μ_c, mass, log10 inertia ratio). ``com`` is
    the centre of mass in the crop frame (m).
    """

    mask: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    outcomes: np.ndarray
    properties: np.ndarray
    com: np.ndarray
    outline: np.ndarray
    shape: str = ""
    #: the crop frame's angle from the image axes (rad)
    angle: float = 0.0
    #: the physics model's prediction of every push from the priors (crop frame, like
    #: ``outcomes``) and the priors' RMS residual (m, m, rad): what ``hybrid`` is given
    physics: np.ndarray | None = None
    physics_rms: np.ndarray | None = None
    #: the fit's pressure centre (x, y, crop frame), μ_c and c (m)
    physics_params: np.ndarray | None = None

    def rotated(self, angle: float, config: RepresentationConfig) -> PushTuple:
        """The same tuple seen in a crop frame turned by ``angle`` more (mask re-sampled)."""
        mask = crop_mask(self.mask, config.metres_per_pixel, np.zeros(2), angle, config)
        props = self.properties.copy()
        props[0:2] = rotate_vectors(props[0:2], angle)
        props[2:4] = rotate_vectors(props[2:4], angle)
        return PushTuple(
            mask=mask,
            starts=rotate_vectors(self.starts, angle),
            ends=rotate_vectors(self.ends, angle),
            outcomes=rotate_vectors(self.outcomes, angle),
            properties=props,
            com=rotate_vectors(self.com, angle),
            outline=rotate_vectors(self.outline, angle),
            shape=self.shape,
            angle=self.angle + angle,
            physics=None if self.physics is None else rotate_vectors(self.physics, angle),
            physics_rms=self.physics_rms,
            physics_params=None if self.physics_params is None else np.r_[
                rotate_vectors(self.physics_params[:2], angle), self.physics_params[2:]],
        )


def shard_seed(seed: int, shape: str, config: int) -> list[int]:
    """A seed sequence for one shard's tuples, independent of shard order."""
    key = hashlib.sha256(f"{shape}:{config}".encode()).digest()
    return [seed, int.from_bytes(key[:8], "little")]


def is_validation(shape: str, config: int) -> bool:
    digest = hashlib.sha256(f"val:{shape}:{config}".encode()).digest()
    return int.from_bytes(digest[:4], "little") / 2**32 < VALIDATION_FRACTION


def select_shards(directory: Path, split: str, part: str = "all") -> list[tuple[str, int, Path]]:
    """Shards of a dataset for a split (``train``/``test``/``all``; user polygons count as test).

    ``part`` is ``fit`` (training shards minus the validation hold-out), ``validation``, or
    ``all``.
    """
    if split not in SPLITS:
        raise InvalidInputError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    manifest = read_manifest(Path(directory))
    chosen: list[tuple[str, int, Path]] = []
    shapes = manifest.get("shapes", {})
    for entry in manifest.get("shards", {}).values():
        declared = shapes.get(entry["shape"], {}).get("split", "user")
        shard_split = "train" if declared == "train" else "test"
        if split != "all" and shard_split != split:
            continue
        held = is_validation(entry["shape"], int(entry["config"]))
        if (part == "fit" and held) or (part == "validation" and not held):
            continue
        chosen.append((entry["shape"], int(entry["config"]), Path(directory) / entry["file"]))
    chosen.sort(key=lambda t: (t[0], t[1]))
    if not chosen:
        which = {"fit": " outside the validation hold-out", "validation": " held out for "
                 "validation", "all": ""}[part]  # fmt: skip
        raise DatasetError(f"{directory}: no {split}-split shards{which} in this dataset")
    return chosen


def read_shard(path: Path) -> dict[str, np.ndarray]:
    try:
        table = pq.read_table(path, columns=_READ_COLUMNS)
    except (OSError, pa.ArrowInvalid, KeyError) as err:
        raise DatasetError(f"{path}: unreadable shard ({err})") from err
    cols = {name: table.column(name).to_numpy(zero_copy_only=False) for name in _READ_COLUMNS}
    if len(cols["dx"]) < PUSHES_PER_TUPLE:
        raise DatasetError(f"{path}: {len(cols['dx'])} pushes, a tuple needs {PUSHES_PER_TUPLE}")
    return cols


def shard_tuples(
    cols: dict[str, np.ndarray],
    count: int,
    rng: np.random.Generator,
    config: RepresentationConfig,
    pushes: int = PUSHES_PER_TUPLE,
    rotate: bool = True,
    picks: np.ndarray | None = None,
) -> list[PushTuple]:
    """``count`` tuples of ``pushes`` pushes from one shard's columns, each at a random angle;
    ``picks`` (count, pushes) names the pushes instead of drawing them."""
    mask224 = unpack_mask(cols["mask"][0], MASK_SIZE)
    centre = mask_centroid(mask224, METRES_PER_PIXEL)
    outline = mask_contour(mask224, METRES_PER_PIXEL, (0.0, 0.0)) - centre
    yaw = float(cols["pose_before_theta"][0])
    starts = np.stack([cols["pusher_start_x"], cols["pusher_start_y"]], -1)
    ends = np.stack([cols["pusher_end_x"], cols["pusher_end_y"]], -1)
    # Outcomes are stored in the object frame for the reference point; the models see the
    # centroid's motion in the crop frame, which starts aligned with the image.
    origin = np.array([cols["pose_before_x"][0], cols["pose_before_y"][0]])
    delta = np.stack([cols["dx"], cols["dy"], cols["dtheta"]], -1)
    delta_world = centroid_displacement(rotate_vectors(delta, yaw), centre - origin)
    c, s = math.cos(yaw), math.sin(yaw)
    com_obj = np.array([cols["com_x"][0], cols["com_y"][0]])
    com_world = origin + np.array(
        [c * com_obj[0] - s * com_obj[1], s * com_obj[0] + c * com_obj[1]]
    )
    out: list[PushTuple] = []
    for k in range(count):
        angle = float(rng.uniform(-math.pi, math.pi)) if rotate else 0.0
        pick = rng.choice(len(delta), size=pushes, replace=False) if picks is None else picks[k]
        com = to_crop_frame(com_world, centre, angle)
        origin_crop = to_crop_frame(origin, centre, angle) / config.half_extent
        props = np.array(
            [
                origin_crop[0],
                origin_crop[1],
                com[0] / config.half_extent,
                com[1] / config.half_extent,
                cols["surface_friction"][0],
                cols["contact_friction"][0],
                cols["mass"][0],
                math.log10(cols["inertia_ratio"][0]),
            ],
            dtype=np.float32,
        )
        out.append(
            PushTuple(
                mask=crop_mask(mask224, METRES_PER_PIXEL, centre, angle, config),
                starts=to_crop_frame(starts[pick], centre, angle),
                ends=to_crop_frame(ends[pick], centre, angle),
                outcomes=rotate_vectors(delta_world[pick], angle),
                properties=props,
                com=com,
                outline=rotate_vectors(outline, angle),
                shape=str(cols["shape"][0]),
                angle=angle,
            )
        )
    return out


#: One shard's tuples: (its path, shape, configuration, columns, count, rng, representation,
#: rotate) -> the tuples.
TupleMaker = Callable[
    [Path, str, int, dict[str, np.ndarray], int, np.random.Generator, RepresentationConfig, bool],
    list[PushTuple],
]


def plain_tuples(
    path: Path,
    shape: str,
    config: int,
    cols: dict[str, np.ndarray],
    count: int,
    rng: np.random.Generator,
    rep: RepresentationConfig,
    rotate: bool,
) -> list[PushTuple]:
    """`shard_tuples` as a `TupleMaker`: the shard's tuples without physics."""
    return shard_tuples(cols, count, rng, rep, rotate=rotate)


def stream_tuples(
    shards: list[tuple[str, int, Path]],
    config: RepresentationConfig,
    seed: int,
    tuples_per_config: int = TUPLES_PER_CONFIG,
    shuffle: bool = True,
    buffer_shards: int = 16,
    make: TupleMaker | None = None,
) -> Iterator[PushTuple]:
    """Every shard's tuples once, in an order fixed by ``seed``; memory: ``buffer_shards`` shards.

    With ``shuffle`` the shard order is permuted and tuples are mixed across a buffer of shards,
    so a batch is not one object; without it the stream is in shard order (evaluation). ``make``
    makes one shard's tuples (default ``plain_tuples``; the physics fits attached:
    ``pushbot.model.physics_features.physics_tuples``).
    """
    make = plain_tuples if make is None else make
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(shards)) if shuffle else np.arange(len(shards))
    buffer: list[PushTuple] = []
    for n, index in enumerate(order, start=1):
        shape, cfg_index, path = shards[index]
        shard_rng = np.random.default_rng(shard_seed(seed, shape, cfg_index))
        buffer.extend(make(path, shape, cfg_index, read_shard(path), tuples_per_config,
                           shard_rng, config, shuffle))  # fmt: skip
        if len(buffer) >= buffer_shards * tuples_per_config or n == len(order):
            if shuffle:
                buffer = [buffer[i] for i in rng.permutation(len(buffer))]
            yield from buffer
            buffer = []


def pad_outlines(outlines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(B, V, 2) outlines padded by repeating each one's last vertex, and their sizes (B,)."""
    size = max(len(o) for o in outlines)
    padded = np.stack([np.concatenate([o, np.repeat(o[-1:], size - len(o), 0)]) for o in outlines])
    return padded, np.array([len(o) for o in outlines], dtype=np.int64)


def collate(tuples: list[PushTuple]) -> dict[str, np.ndarray]:
    """Stack tuples with the same number of pushes into batch arrays (float32; outlines padded,
    ``outline_size`` their vertex counts)."""
    outline, outline_size = pad_outlines([t.outline for t in tuples])
    physics = {}
    if all(t.physics is not None for t in tuples):
        physics = {"physics": np.stack([t.physics for t in tuples]).astype(np.float32),
                   "physics_rms": np.stack([t.physics_rms for t in tuples]).astype(np.float32)}
    return {
        **physics,
        "outline": outline.astype(np.float32),
        "outline_size": outline_size,
        "mask": np.stack([t.mask for t in tuples]).astype(np.float32),
        "starts": np.stack([t.starts for t in tuples]).astype(np.float32),
        "ends": np.stack([t.ends for t in tuples]).astype(np.float32),
        "outcomes": np.stack([t.outcomes for t in tuples]).astype(np.float32),
        "properties": np.stack([t.properties for t in tuples]).astype(np.float32),
        "com": np.stack([t.com for t in tuples]).astype(np.float32),
    }
