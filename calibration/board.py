"""Calibration boards (chessboard, ChArUco): parsing their spec, their geometry, detection."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from hardware.errors import InvalidInputError

#: Below this variance of the Laplacian an image is too blurred to locate corners well.
MIN_SHARPNESS = 30.0
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
SPEC_HELP = (
    "chessboard:COLSxROWS:SQUARE_M (inner corners) or "
    "charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT] (squares; DICT e.g. DICT_4X4_50)"
)


@dataclass(frozen=True)
class Detection:
    """Board corners found in one image: pixels and the matching board-frame points (m)."""

    image_points: np.ndarray  # (N, 2) float32
    object_points: np.ndarray  # (N, 3) float32, z = 0 on the board


@dataclass(frozen=True)
class Board:
    """A planar board. `cols` x `rows` are inner corners (chessboard) or squares (ChArUco)."""

    kind: Literal["chessboard", "charuco"]
    cols: int
    rows: int
    square: float
    marker: float | None = None
    dictionary: str = "DICT_4X4_50"

    @classmethod
    def parse(cls, spec: str) -> Board:
        """A board from its command-line spec (see SPEC_HELP)."""
        parts = spec.split(":")
        try:
            kind = parts[0]
            match = re.fullmatch(r"(\d+)x(\d+)", parts[1])
            if kind not in ("chessboard", "charuco") or match is None:
                raise ValueError
            cols, rows = int(match[1]), int(match[2])
            square = float(parts[2])
            if kind == "chessboard" and len(parts) == 3:
                board = cls("chessboard", cols, rows, square)
            elif kind == "charuco" and len(parts) in (4, 5):
                dictionary = parts[4] if len(parts) == 5 else "DICT_4X4_50"
                board = cls("charuco", cols, rows, square, float(parts[3]), dictionary)
            else:
                raise ValueError
        except (IndexError, ValueError):
            raise InvalidInputError(f"board {spec!r}: expected {SPEC_HELP}") from None
        board.validate(spec)
        return board

    def validate(self, spec: str) -> None:
        if not (3 <= min(self.cols, self.rows) and max(self.cols, self.rows) <= 60):
            raise InvalidInputError(f"board {spec!r}: needs 3 to 60 corners or squares each way")
        if not 0.001 <= self.square <= 0.5:
            raise InvalidInputError(f"board {spec!r}: the square must be 1 mm to 0.5 m")
        if self.kind == "charuco":
            if self.marker is None or not 0 < self.marker < self.square:
                raise InvalidInputError(f"board {spec!r}: the marker must be smaller than a square")
            if not hasattr(cv2.aruco, self.dictionary):
                raise InvalidInputError(f"board {spec!r}: unknown ArUco dictionary")

    @property
    def name(self) -> str:
        extra = f":{self.marker}:{self.dictionary}" if self.kind == "charuco" else ""
        return f"{self.kind}:{self.cols}x{self.rows}:{self.square}{extra}"

    def corner_grid(self) -> np.ndarray:
        """Chessboard inner corners in the board frame, in OpenCV's detection order (m)."""
        grid = np.zeros((self.rows * self.cols, 3), np.float32)
        grid[:, :2] = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square
        return grid

    def _charuco(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square, self.marker, dictionary)

    def detect(self, gray: np.ndarray) -> Detection | str:
        """The board's corners in a greyscale image, or the reason it was not usable."""
        sharpness = float(cv2.Laplacian(gray, cv2.CV_64F).var())
        if sharpness < MIN_SHARPNESS:
            return f"blurred (sharpness {sharpness:.1f} < {MIN_SHARPNESS})"
        if self.kind == "chessboard":
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            found, corners = cv2.findChessboardCorners(gray, (self.cols, self.rows), flags=flags)
            if not found:
                return "no board found"
            corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), SUBPIX_CRITERIA)
            return Detection(corners.reshape(-1, 2), self.corner_grid())
        board = self._charuco()
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
        if ids is None or len(ids) < 6:
            return f"no board found ({0 if ids is None else len(ids)} ChArUco corners, need 6)"
        object_points, image_points = board.matchImagePoints(corners, ids)
        return Detection(image_points.reshape(-1, 2), object_points.reshape(-1, 3))

    def render(self, pixels_per_square: int, margin_squares: float = 1.0) -> np.ndarray:
        """An image of the board (white margin), e.g. to print or to texture a simulated one."""
        if self.kind == "charuco":
            size = (
                int(round((self.cols + 2 * margin_squares) * pixels_per_square)),
                int(round((self.rows + 2 * margin_squares) * pixels_per_square)),
            )
            margin = int(round(margin_squares * pixels_per_square))
            return self._charuco().generateImage(size, marginSize=margin)
        squares_x, squares_y = self.cols + 1, self.rows + 1
        margin = int(round(margin_squares * pixels_per_square))
        image = np.full(
            (
                squares_y * pixels_per_square + 2 * margin,
                squares_x * pixels_per_square + 2 * margin,
            ),
            255,
            np.uint8,
        )
        for j in range(squares_y):
            for i in range(squares_x):
                if (i + j) % 2 == 0:
                    y0, x0 = margin + j * pixels_per_square, margin + i * pixels_per_square
                    image[y0 : y0 + pixels_per_square, x0 : x0 + pixels_per_square] = 0
        return image
