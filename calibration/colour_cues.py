"""Colour as evidence of one object or two, in spite of shading: chromaticity (r, g) =
(R, G) / (R + G + B), which shading (a face turned from the light, a curved surface) leaves
alone as it scales R, G and B alike, and brightness beyond what shading does."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Two colours whose brightness differs by more than this ratio differ, whatever their
#: chromaticity (black and white have one; shading changes brightness less).
BRIGHTNESS_RATIO = 2.0
#: Medians are taken over at most this many pixels (every n-th).
MEDIAN_SAMPLES = 2000


@dataclass(frozen=True)
class Paint:
    """The median colour of a set of pixels: chromaticity (r, g) and brightness R + G + B."""

    chroma: np.ndarray
    brightness: float

    def distance(self, other: Paint) -> float:
        """100 x the distance between the chromaticities, or 100 when the brightnesses differ
        by more than `BRIGHTNESS_RATIO`."""
        low, high = sorted((self.brightness, other.brightness))
        if high > BRIGHTNESS_RATIO * low:
            return 100.0
        return float(100.0 * np.linalg.norm(self.chroma - other.chroma))


@dataclass
class ColourCues:
    """The chromaticity and brightness of every pixel of an RGB image, and the paints of
    labelled pieces of it (cached)."""

    chroma: np.ndarray  # (H, W, 2) float32
    brightness: np.ndarray  # (H, W) float32
    _paints: dict[int, Paint] = field(default_factory=dict)

    @classmethod
    def of(cls, colour: np.ndarray) -> ColourCues:
        rgb = colour.astype(np.float32)
        total = rgb.sum(axis=2) + 1.0
        return cls(rgb[:, :, :2] / total[:, :, None], total)

    def paint(self, where: np.ndarray, box: tuple[slice, slice] | None = None) -> Paint:
        """The median colour of the pixels `where` (a mask over `box`, or the whole image)."""
        chroma = self.chroma if box is None else self.chroma[box]
        brightness = self.brightness if box is None else self.brightness[box]
        rows, cols = np.nonzero(where)
        step = max(1, len(rows) // MEDIAN_SAMPLES)
        rows, cols = rows[::step], cols[::step]
        if len(rows) == 0:
            return Paint(np.zeros(2, np.float32), 1.0)
        return Paint(np.median(chroma[rows, cols], axis=0),
                     float(np.median(brightness[rows, cols])))  # fmt: skip

    def piece_paint(self, label: int, labels: np.ndarray) -> Paint:
        """The paint of the piece `label` of `labels` (cached)."""
        if label not in self._paints:
            self._paints[label] = self.paint(labels == label)
        return self._paints[label]

    def like(self, rows: np.ndarray, cols: np.ndarray, box: tuple[slice, slice], paint: Paint,
             split: float, brightness: bool = True) -> np.ndarray:
        """(N,) bool: which pixels (`rows`, `cols` in `box`) have the colour `paint` (the
        chromaticity within `split` / 100, and with `brightness` the brightness within
        `BRIGHTNESS_RATIO`: without, a shadow of the paint is like it)."""
        chroma = self.chroma[box][rows, cols]
        close = np.linalg.norm(chroma - paint.chroma, axis=1) * 100.0 <= split
        if not brightness:
            return close
        ratio = self.brightness[box][rows, cols] / paint.brightness
        return close & (ratio <= BRIGHTNESS_RATIO) & (ratio >= 1.0 / BRIGHTNESS_RATIO)
