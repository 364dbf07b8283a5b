"""The model's input representation: mask crops, action maps, whole-tuple rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from support import examples

from hardware.errors import InvalidInputError
from pushbot.model.representation import (
    RepresentationConfig,
    action_maps,
    crop_mask,
    mask_centroid,
    pixel_grid,
    rotate_vectors,
    to_crop_frame,
)
from pushbot.model.tuples import PushTuple
from sim_backend.geometry import perimeter_points, pusher_path, rasterize_polygon, transform_points
from sim_backend.shapes import get_shape

MPP = 0.003
FINE = RepresentationConfig(crop_px=100)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0.5, b > 0.5
    return float((a & b).sum() / max((a | b).sum(), 1))


def world_mask(vertices: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    return rasterize_polygon(transform_points(vertices, np.array(pose)), MPP, 224)


@pytest.mark.parametrize("angle", [0.0, 0.6, -2.5])
def test_crop_shows_the_polygon_in_the_crop_frame(angle: float) -> None:
    shape = get_shape("l_shape_12x9")
    pose = (0.02, -0.01, 0.9)
    mask = world_mask(shape.vertices, pose)
    centre = mask_centroid(mask, MPP)
    crop = crop_mask(mask, MPP, centre, angle, FINE)
    world = transform_points(shape.vertices, np.array(pose))
    expected = rasterize_polygon(to_crop_frame(world, centre, angle), FINE.metres_per_pixel, 100)
    assert crop.shape == (100, 100)
    assert iou(crop, expected) > 0.9


def test_mask_centroid_is_the_polygon_centre() -> None:
    shape = get_shape("rect_10x8")
    mask = world_mask(shape.vertices, (0.03, -0.02, 0.0))
    assert np.allclose(mask_centroid(mask, MPP), [0.03, -0.02], atol=0.002)
    with pytest.raises(InvalidInputError, match="empty"):
        mask_centroid(np.zeros((224, 224), np.uint8), MPP)


def test_action_maps_peak_at_the_start_and_vanish_at_the_end() -> None:
    cfg = RepresentationConfig(crop_px=64)
    grid = pixel_grid(cfg)
    start, end = torch.tensor([[0.05, 0.02]]), torch.tensor([[0.02, 0.0]])
    maps = action_maps(start, end, grid, cfg)[0]
    s_map, t_map = maps[0], maps[1]
    s_peak = np.unravel_index(int(s_map.argmax()), s_map.shape)
    t_low = np.unravel_index(int(t_map.argmin()), t_map.shape)
    assert np.allclose(grid[s_peak].numpy(), [0.05, 0.02], atol=cfg.metres_per_pixel)
    assert np.allclose(grid[t_low].numpy(), [0.02, 0.0], atol=cfg.metres_per_pixel)
    assert 0.0 < float(s_map.min()) and float(s_map.max()) <= 1.0
    assert float(t_map.min()) >= 0.0


def test_action_maps_do_not_depend_on_the_resolution() -> None:
    """`c` is normalised to the image size: the same point has the same value at 32 and 64 px."""
    start, end = torch.tensor([[0.0, 0.0]]), torch.tensor([[0.03, 0.0]])
    values = []
    for px in (32, 64):
        cfg = RepresentationConfig(crop_px=px)
        maps = action_maps(start, end, pixel_grid(cfg), cfg)[0]
        point = torch.tensor([0.1, 0.05])
        s = torch.exp(-torch.linalg.vector_norm(point - start[0]) / (cfg.map_scale * cfg.crop_m))
        grid = pixel_grid(cfg)
        idx = torch.linalg.vector_norm(grid - point, dim=-1).argmin()
        values.append(float(maps[0].flatten()[idx]))
        assert abs(values[-1] - float(s)) < 0.05
    assert abs(values[0] - values[1]) < 0.05


def _tuple_for(vertices: np.ndarray, angle: float, push_s: np.ndarray, outcomes: np.ndarray):
    """A tuple built directly from a polygon, pushes and outcomes, all turned by ``angle``."""
    world = transform_points(vertices, np.array([0.0, 0.0, angle]))
    mask = rasterize_polygon(world, FINE.metres_per_pixel, FINE.crop_px)
    contacts, normals = perimeter_points(world, push_s)
    starts, ends = pusher_path(contacts, normals, 0.2, 0.03, 0.00475, 0.001)
    turned = rotate_vectors(outcomes, angle)
    return PushTuple(
        mask=mask.astype(np.float32), starts=starts, ends=ends, outcomes=turned,
        properties=np.zeros(8, np.float32), com=np.zeros(2), outline=world,
    )  # fmt: skip


@settings(max_examples=examples(25), deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    dx=st.floats(-0.03, 0.03),
    dy=st.floats(-0.03, 0.03),
    dtheta=st.floats(-0.5, 0.5),
    s=st.floats(0.0, 0.999),
)
def test_rotating_a_tuple_rotates_its_labels_with_it(angle, dx, dy, dtheta, s) -> None:
    """Turning a whole tuple equals building it from the turned scene; labels turn rigidly."""
    shape = get_shape("l_shape_12x9")
    vertices = shape.vertices - shape.vertices.mean(axis=0)
    outcomes = np.array([[dx, dy, dtheta], [dy, -dx, -dtheta]])
    push_s = np.array([s, (s + 0.5) % 1.0])
    base = _tuple_for(vertices, 0.0, push_s, outcomes)
    turned = base.rotated(angle, FINE)
    direct = _tuple_for(vertices, angle, push_s, outcomes)
    assert np.allclose(turned.starts, direct.starts, atol=1e-9)
    assert np.allclose(turned.ends, direct.ends, atol=1e-9)
    assert np.allclose(turned.outcomes, direct.outcomes, atol=1e-12)
    assert np.allclose(turned.outline, direct.outline, atol=1e-9)
    # Translation magnitude and rotation are invariant; the direction turns by `angle`.
    assert np.allclose(np.hypot(*turned.outcomes[:, :2].T), np.hypot(*outcomes[:, :2].T))
    assert np.allclose(turned.outcomes[:, 2], outcomes[:, 2])
    assert iou(turned.mask, direct.mask) > 0.85
    back = turned.rotated(-angle, FINE)
    assert np.allclose(back.outcomes, base.outcomes, atol=1e-12)


def test_bad_representation_settings_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="crop_px"):
        RepresentationConfig(crop_px=4)
    with pytest.raises(InvalidInputError, match="crop_m"):
        RepresentationConfig(crop_m=3.0)
