"""One object is one object: the pieces depth breaks an object into are joined unless the frame
shows two (a gap of table, a step with both sides on the table and two colours), on the real
single-object frames, on real frames broken on purpose, and on simulated scenes with exact
instance labels (`sim_backend.instance_scenes`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibration.perception import PerceptionConfig, perceive_objects
from pushbot.eval.instances import (
    INSTANCE_TARGETS,
    match_instances,
    score_real_single,
    score_sim_scenes,
)
from pushbot.eval.perception import TABLETOP_K, TABLETOP_WORKSPACE, load_frames

REAL = Path(__file__).resolve().parent / "data" / "real"
CONFIG = PerceptionConfig(TABLETOP_WORKSPACE)


def test_every_real_single_object_frame_gives_one_object_with_its_mask():
    for use_colour in (True, False):
        result = score_real_single(REAL / "tabletop_depth", CONFIG, use_colour)
        assert result["found_as_one"] == 5, result["frames"]
        assert result["min_iou"] >= INSTANCE_TARGETS["real_single_min_iou"]
        if use_colour:
            assert result["mean_iou"] >= INSTANCE_TARGETS["real_single_mean_iou"]


def table_depth(frame, T_world_table: np.ndarray) -> np.ndarray:
    """The depth each pixel would have if it saw the table plane (m)."""
    k = TABLETOP_K
    v, u = np.mgrid[0:k.height, 0:k.width].astype(float)
    rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1)
    T_table_camera = np.linalg.inv(T_world_table) @ frame.T_world_camera
    direction = rays @ T_table_camera[:3, :3].T  # in the table frame, per unit of depth
    return -T_table_camera[2, 3] / direction[..., 2]


@pytest.mark.parametrize("index", [0, 2])  # the flashlight and the bottle: long objects
def test_a_real_object_broken_in_depth_stays_one_unless_the_table_shows_between(index):
    """A 12-pixel strip across the object is set to the table's depth (a thin part depth sees
    as table): with the object's colour still there it is one object, and its mask keeps the
    strip; with the table's colour painted over the strip too (a real gap of table), two."""
    frame = load_frames(REAL / "tabletop_depth")[index]
    whole = perceive_objects(frame.depth, TABLETOP_K, frame.T_world_camera, CONFIG,
                             colour=frame.colour).objects[0]  # fmt: skip
    rows, cols = np.nonzero(whole.mask_image)
    axis = np.cov(np.stack([rows, cols]))
    direction = np.linalg.eigh(axis)[1][:, -1]  # along the object
    along = (np.stack([rows, cols], 1) - [rows.mean(), cols.mean()]) @ direction
    strip = np.zeros(whole.mask_image.shape, bool)
    strip[rows[np.abs(along) < 6], cols[np.abs(along) < 6]] = True
    strip = np.ascontiguousarray(strip)
    depth = frame.depth[..., 0].copy()
    depth[strip] = table_depth(frame, whole.T_world_table)[strip]
    broken = perceive_objects(depth, TABLETOP_K, frame.T_world_camera, CONFIG,
                              colour=frame.colour)  # fmt: skip
    assert len(broken.objects) == 1
    kept = broken.objects[0].mask_image > 0
    assert kept[strip].mean() > 0.5  # the strip, of the object's colour, is the object's
    reference = frame.reference
    assert (kept & reference).sum() / (kept | reference).sum() > 0.7

    table_colour = np.median(frame.colour[~(whole.mask_image > 0)].reshape(-1, 3), axis=0)
    painted = frame.colour.copy()
    grown = np.zeros_like(strip)
    for shift in range(-3, 4):  # the strip, 3 px wider: no object colour left at its edges
        grown |= np.roll(strip, shift, axis=int(abs(direction[1]) > abs(direction[0])))
    painted[grown] = table_colour
    depth[grown] = table_depth(frame, whole.T_world_table)[grown]
    apart = perceive_objects(depth, TABLETOP_K, frame.T_world_camera, CONFIG, colour=painted)
    assert len(apart.objects) == 2


def test_simulated_scenes_objects_are_found_whole():
    """20 held-out scenes (thin, notched, multi-height, two-colour, depth-broken and touching
    objects): most objects whole, and the kinds that depth breaks are joined. (The full set
    is `pushbot evaluate perception`'s; the pipeline before grouping found 49% whole.)"""
    result = score_sim_scenes(range(1000, 1020))
    assert result["found_whole_fraction"] >= 0.85
    kinds = result["by_kind"]
    for kind in ("depth_broken", "thin_handle", "multi_height", "notched", "touching_pair"):
        assert kinds[kind]["found_whole"] >= kinds[kind]["objects"] - 1, (kind, kinds[kind])


def test_instance_matching_counts_splits_and_merges():
    truth = np.zeros((10, 30), np.int32)
    truth[:, :10], truth[:, 10:20], truth[:, 20:] = 1, 2, 3
    one = truth == 1
    left, right = truth == 2, truth == 2  # object 2 in two pieces
    left[:, 15:], right[:, :15] = False, False
    merged = (truth == 3) | one  # objects 1 and 3 as one
    rows = {r["id"]: r for r in match_instances(truth, [one, left, right, merged])}
    assert rows[2]["over_split"] and not rows[2]["whole"]
    assert rows[1]["whole"] and not rows[1]["under_split"]  # its best match is itself
    assert rows[3]["under_split"] and not rows[3]["whole"]  # its best match holds object 1 too
