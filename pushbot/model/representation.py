"""The model's view of a push (paper §4.1): a mask crop, pusher start/end, and action maps.

Everything the models see lives in the *crop frame*: origin at the object's mask centroid, axes
those of the top-down image turned by the tuple's augmentation angle, metres. A tuple is a set of
pushes on one object at one pose, so one mask serves all of them. Action maps (Eqs. 1-3) are made
from the pusher's start and end points inside the model (:func:`action_maps`), so the same code
serves training and the planner.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch

from hardware.errors import InvalidInputError
from sim_backend.planar import rotation


@dataclass(frozen=True)
class RepresentationConfig:
    """How a push is shown to a model.

    ``crop_m`` is the side of the square crop around the object centre (the paper: 100 px of a
    3 mm/px image, 0.3 m); ``crop_px`` its resolution; ``map_scale`` the distance normaliser
    ``c`` of Eqs. 1-2 as a fraction of the crop side in pixels, so maps do not change with the
    resolution.
    """

    crop_px: int = 40
    crop_m: float = 0.3
    map_scale: float = 0.15

    def __post_init__(self) -> None:
        if not 8 <= self.crop_px <= 256:
            raise InvalidInputError(f"crop_px must be within 8..256, got {self.crop_px}")
        if not 0.05 <= self.crop_m <= 1.0:
            raise InvalidInputError(f"crop_m must be within 0.05..1.0 m, got {self.crop_m}")
        if not 0.01 <= self.map_scale <= 2.0:
            raise InvalidInputError(f"map_scale must be within 0.01..2, got {self.map_scale}")

    @property
    def metres_per_pixel(self) -> float:
        return self.crop_m / self.crop_px

    @property
    def half_extent(self) -> float:
        """Half the crop side; coordinates given to networks are divided by it."""
        return self.crop_m / 2.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def mask_centroid(mask: np.ndarray, metres_per_pixel: float) -> np.ndarray:
    """World (x, y) of the centroid of a top-down mask centred on the world origin.

    Row 0 is the +y edge (the simulator's convention); raises when the mask is empty.
    """
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        raise InvalidInputError("the object mask is empty")
    size = mask.shape[0]
    x = (cols.mean() + 0.5 - mask.shape[1] / 2.0) * metres_per_pixel
    y = -(rows.mean() + 0.5 - size / 2.0) * metres_per_pixel
    return np.array([x, y])


def crop_mask(
    mask: np.ndarray,
    metres_per_pixel: float,
    centre: np.ndarray,
    angle: float,
    config: RepresentationConfig,
) -> np.ndarray:
    """The crop of a top-down mask around ``centre`` (world), turned by ``angle``: float32 in [0,1].

    The crop frame's axes are the world's turned by ``angle`` (CCW), so a point ``p`` of the world
    appears at ``R(angle) @ (p - centre)``. The mask is warped at its own resolution, then
    area-averaged down to ``crop_px`` so thin parts stay visible as grey values.
    """
    if mask.ndim != 2 or mask.shape[0] != mask.shape[1]:
        raise InvalidInputError(f"a top-down mask must be square, got shape {mask.shape}")
    size = mask.shape[0]
    native = max(config.crop_px, int(round(config.crop_m / metres_per_pixel)))
    scale = config.crop_m / native / metres_per_pixel  # source pixels per native crop pixel
    # Map crop pixel (col, row) -> source pixel: crop point q (metres, crop frame) comes from
    # world p = centre + R(-angle) q; the image has x along cols and y against rows.
    # Crop pixel (u, v) is crop point q = m_n (u + .5 - h, -(v + .5 - h)), world point
    # centre + R(-angle) q, source pixel (x / mpp + size/2 - .5, -y / mpp + size/2 - .5).
    c, s = math.cos(angle), math.sin(angle)
    half = native / 2.0
    m_src = np.array([[scale * c, -scale * s, 0.0], [scale * s, scale * c, 0.0]])
    offset = np.array([0.5 - half, 0.5 - half])
    m_src[0, 2] = centre[0] / metres_per_pixel + m_src[0, :2] @ offset + size / 2.0 - 0.5
    m_src[1, 2] = -centre[1] / metres_per_pixel + m_src[1, :2] @ offset + size / 2.0 - 0.5
    warped = cv2.warpAffine(
        mask.astype(np.float32),
        m_src,
        (native, native),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    if native != config.crop_px:
        warped = cv2.resize(warped, (config.crop_px, config.crop_px), interpolation=cv2.INTER_AREA)
    return np.clip(warped, 0.0, 1.0).astype(np.float32)


def to_crop_frame(points_world: np.ndarray, centre: np.ndarray, angle: float) -> np.ndarray:
    """World points (..., 2) into the crop frame."""
    return (np.asarray(points_world, dtype=np.float64) - centre) @ rotation(angle).T


def rotate_vectors(vectors: np.ndarray, angle: float) -> np.ndarray:
    """Rotate the (dx, dy) part of (..., 2|3) outcome vectors by ``angle``; dθ is unchanged."""
    out = np.array(vectors, dtype=np.float64, copy=True)
    out[..., :2] = out[..., :2] @ rotation(angle).T
    return out


def pixel_grid(config: RepresentationConfig, device: torch.device | None = None) -> torch.Tensor:
    """(crop_px, crop_px, 2) crop-frame coordinates (m) of the pixel centres; row 0 is +y."""
    n = config.crop_px
    idx = torch.arange(n, dtype=torch.float32, device=device) + 0.5 - n / 2.0
    idx = idx * config.metres_per_pixel
    y, x = torch.meshgrid(-idx, idx, indexing="ij")
    return torch.stack([x, y], dim=-1)


def action_maps(
    starts: torch.Tensor, ends: torch.Tensor, grid: torch.Tensor, config: RepresentationConfig
) -> torch.Tensor:
    """Eqs. 1-3: the start map ``exp(-d_s / c)`` and the end map ``d_t / c`` per push.

    ``starts``/``ends``: (..., 2) crop-frame metres; returns (..., 2, crop_px, crop_px). ``c`` is
    ``map_scale`` times the crop side, distances in pixels.
    """
    c = config.map_scale * config.crop_px * config.metres_per_pixel  # metres
    ds = torch.linalg.vector_norm(grid - starts[..., None, None, :], dim=-1)
    dt = torch.linalg.vector_norm(grid - ends[..., None, None, :], dim=-1)
    return torch.stack([torch.exp(-ds / c), dt / c], dim=-3)


def centroid_displacement(delta_world: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Outcomes of the reference point -> outcomes of a point ``offset`` away from it (world).

    The models predict how the mask centroid moves (what perception measures); the simulator
    reports the polygon's reference point. A point at ``offset`` moves by ``d + (R(dθ) - I) r``.
    """
    d = np.array(delta_world, dtype=np.float64, copy=True)
    c, s = np.cos(d[..., 2]), np.sin(d[..., 2])
    ox, oy = float(offset[0]), float(offset[1])
    d[..., 0] += c * ox - s * oy - ox
    d[..., 1] += s * ox + c * oy - oy
    return d
