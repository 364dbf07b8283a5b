"""The pybullet push world: each measured pybullet trap has a guard here."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely.geometry
from shapely.geometry import Polygon

from sim_backend.bullet import p
from sim_backend.geometry import convex_split, rasterize_polygon, transform_points
from sim_backend.physics import PushWorld, prism_inertia
from sim_backend.planar import REFERENCE_SETTINGS
from sim_backend.properties import ObjectProperties
from sim_backend.shapes import get_shape

BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
FACE = np.array([-0.05, 0.0]), np.array([1.0, 0.0])


def props(**kw: float) -> ObjectProperties:
    base = dict(
        mass=0.2,
        com_x=0.0,
        com_y=0.0,
        inertia_ratio=1.0,
        contact_friction=1.0,
        surface_friction=0.5,
    )
    base.update(kw)
    return ObjectProperties(**base)


@pytest.fixture
def world():
    w = PushWorld(REFERENCE_SETTINGS)
    yield w
    w.close()


def push_box(
    world: PushWorld, offset: float, angle_deg: float, yaw: float = 0.0, **kw: float
) -> np.ndarray:
    world.load_object(BOX, props(**kw))
    world.set_pose(np.array([0.0, 0.0, yaw]))
    world.settle()
    return world.push(np.array([-0.05, offset]), FACE[1], math.radians(angle_deg), 0.03).delta


def test_centred_push_translates_straight_by_the_push_length(world):
    d = push_box(world, 0.0, 0.0)
    assert d[0] == pytest.approx(0.03, abs=0.002)
    assert abs(d[1]) < 5e-4 and abs(math.degrees(d[2])) < 0.5


@pytest.mark.parametrize("mu_s", [0.2, 0.8])
def test_floor_friction_is_the_asked_coefficient(world, mu_s):
    """Friction multiplies: the object carries 1.0 so a sliding object decelerates at mu_s*g."""
    world.load_object(BOX, props(surface_friction=mu_s))
    world.set_pose(np.zeros(3))
    world.settle(0.1)
    p.resetBaseVelocity(world.body, [0.3, 0, 0], [0, 0, 0], physicsClientId=world.client)
    p.stepSimulation(physicsClientId=world.client)
    v1 = p.getBaseVelocity(world.body, physicsClientId=world.client)[0][0]
    p.stepSimulation(physicsClientId=world.client)
    v2 = p.getBaseVelocity(world.body, physicsClientId=world.client)[0][0]
    decel = (v1 - v2) / world.settings.time_step
    assert decel == pytest.approx(mu_s * 9.81, rel=0.15)


def test_sticking_pusher_drags_the_object_tangentially(world):
    """A 45° centred push with mu_c = 1 sticks and drags the object sideways (model: 5.2 mm).

    Guards the teleported-pusher trap: with its pose and velocity reset each step the pusher slid
    over the object, and mu_c = 0.1 and 1 gave the same outcome.
    """
    sticky = push_box(world, 0.0, 45.0, contact_friction=1.0)
    slippery = push_box(world, 0.0, 45.0, contact_friction=0.1)
    assert sticky[1] > 0.003
    assert slippery[1] < 0.5 * sticky[1]


def test_outcome_does_not_depend_on_world_yaw(world):
    """The same object-frame push at world yaws 0-90°: one delta, and world poses turned along."""
    world.load_object(BOX, props())
    outs = [
        world.push_from_rest(math.radians(y), FACE[0] + [0, 0.02], FACE[1], math.radians(15), 0.03)
        for y in range(0, 91, 15)
    ]
    spread = np.ptp([o.delta for o in outs], axis=0)
    assert spread[0] <= 1.5e-3 and spread[1] <= 1.5e-3
    assert math.degrees(spread[2]) <= 1.5
    turned = outs[0].rotated(math.radians(90))
    np.testing.assert_allclose(outs[-1].pose_after, turned.pose_after, atol=1e-9)
    np.testing.assert_allclose(outs[-1].pusher_start, turned.pusher_start, atol=1e-9)
    assert outs[-1].pose_before[2] == pytest.approx(math.radians(90))


def test_mirrored_pushes_give_mirrored_outcomes(world):
    a = push_box(world, 0.02, 20.0)
    b = push_box(world, -0.02, -20.0)
    assert a[0] == pytest.approx(b[0], abs=5e-4)
    assert a[1] == pytest.approx(-b[1], abs=5e-4)
    assert math.degrees(a[2]) == pytest.approx(-math.degrees(b[2]), abs=0.5)


def test_same_push_is_bitwise_repeatable():
    outs = []
    for _ in range(2):
        with PushWorld(REFERENCE_SETTINGS) as w:
            outs.append(push_box(w, 0.01, 10.0))
    assert np.array_equal(outs[0], outs[1])


def test_pose_is_the_object_frame_not_the_com_frame(world):
    world.load_object(BOX, props(com_x=0.03, com_y=-0.02))
    world.set_pose(np.array([0.1, 0.2, 0.5]))
    world.settle()
    assert world.pose() == pytest.approx([0.1, 0.2, 0.5], abs=1e-3)
    com_world = world.com()[:2]
    expected = np.array([0.1, 0.2]) + np.array(
        [[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]]
    ) @ [0.03, -0.02]
    assert com_world == pytest.approx(expected, abs=1e-3)


def test_offset_com_changes_the_rotation(world):
    centred = push_box(world, 0.0, 0.0)
    offset = push_box(world, 0.0, 0.0, com_y=0.02)
    assert math.degrees(offset[2]) > 3.0 > abs(math.degrees(centred[2]))


def test_the_solver_gets_a_uniform_plates_inertia_whatever_ratio_is_drawn(world):
    """Issue 27: the drawn ratio is a recorded property; the solver pushes a uniform plate."""
    world.load_object(BOX, props(inertia_ratio=4.0))
    info = p.getDynamicsInfo(world.body, -1, physicsClientId=world.client)
    expected = prism_inertia(BOX, 0.2, world.settings.thickness, np.zeros(2))
    assert info[2][2] == pytest.approx(expected[2], rel=1e-6)
    assert info[2][0] == pytest.approx(expected[0], rel=1e-6)
    assert info[0] == pytest.approx(0.2)


def test_inertia_is_set_as_asked_when_the_solver_is_given_the_drawn_ratio():
    settings = dataclasses.replace(REFERENCE_SETTINGS, solver_inertia_ratio=None)
    with PushWorld(settings) as world:
        world.load_object(BOX, props(inertia_ratio=4.0))
        info = p.getDynamicsInfo(world.body, -1, physicsClientId=world.client)
    expected = prism_inertia(BOX, 0.2, settings.thickness, np.zeros(2))
    assert info[2][2] == pytest.approx(4.0 * expected[2], rel=1e-6)


@pytest.mark.parametrize("name", ["u_shape_12x10", "star5_12"])
def test_concave_object_keeps_every_convex_piece(world, name):
    """createCollisionShapeArray drops shapes past 16: a ray down through each piece must hit."""
    shape = get_shape(name)
    pieces = convex_split(shape.vertices)
    assert len(pieces) >= 2
    world.load_object(shape.vertices, props())
    world.set_pose(np.zeros(3))
    inside = [Polygon(piece).representative_point() for piece in pieces]
    rays = p.rayTestBatch(
        [[q.x, q.y, 0.5] for q in inside],
        [[q.x, q.y, 0.0] for q in inside],
        physicsClientId=world.client,
    )
    assert [hit[0] for hit in rays] == [world.body] * len(pieces)
    assert all(hit[3][2] > world.settings.thickness for hit in rays)  # the top face, not a support
    world.settle(0.5)  # and the supports (sent after the pieces) keep it level
    _, quat = p.getBasePositionAndOrientation(world.body, physicsClientId=world.client)
    roll, pitch, _ = p.getEulerFromQuaternion(quat)
    assert abs(math.degrees(roll)) < 0.1 and abs(math.degrees(pitch)) < 0.1


def test_reloading_another_shape_is_not_served_from_a_cache(world):
    """OBJ files are cached by name in pybullet: two shapes must give two footprints."""
    widths = []
    for name in ("rect_10x8", "rect_20x17"):
        shape = get_shape(name)
        world.load_object(shape.vertices, props())
        world.set_pose(np.zeros(3))
        lo, hi = p.getAABB(world.body, -1, physicsClientId=world.client)
        widths.append(hi[0] - lo[0])
    # (pybullet pads each AABB by a fixed collision margin)
    assert widths[1] - widths[0] == pytest.approx(0.10, abs=0.002)


def _rendered_mask(world: PushWorld, size: int, mpp: float) -> np.ndarray:
    """Top-down view from 3 m; pybullet has only a perspective frustum, scaled to the top face."""
    height, near = 3.0, 2.0
    top_face = world.settings.thickness + 2 * world.settings.support_radius
    half = size * mpp / 2 * near / (height - top_face)
    view = p.computeViewMatrix([0, 0, height], [0, 0, 0], [0, 1, 0])
    proj = p.computeProjectionMatrix(-half, half, -half, half, near, 4.0)
    _, _, _, _, seg = p.getCameraImage(
        size, size, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=world.client
    )
    return (np.asarray(seg).reshape(size, size) == world.body).astype(np.uint8)


def test_rasterised_mask_matches_pybullet_renderer(world):
    shape = get_shape("l_shape_12x9")
    pose = np.array([0.03, 0.05, 0.6])
    world.load_object(shape.vertices, props())
    world.set_pose(pose)
    size, mpp = 224, 0.0012  # fine pixels: the comparison is about geometry, not aliasing
    rendered = _rendered_mask(world, size, mpp)
    ours = rasterize_polygon(transform_points(shape.vertices, pose), mpp, size)
    iou = np.logical_and(rendered, ours).sum() / np.logical_or(rendered, ours).sum()
    assert iou > 0.95
    rows = np.nonzero(ours.any(axis=1))[0]
    # The object sits at +y, so it occupies the upper half of the image (row 0 is the +y edge).
    assert rows.mean() < size / 2


@pytest.mark.parametrize("gap", [0.002, 0.0005])
def test_contact_begins_at_the_polygon_face(world, gap):
    """pybullet pads convex meshes by a margin; the pieces are inset so contact is at the face."""
    world.load_object(BOX, props())
    world.set_pose(np.zeros(3))
    x = -0.05 - world.settings.pusher_radius - gap
    p.resetBasePositionAndOrientation(
        world.pusher, [x, 0.0, world.push_height], [0, 0, 0, 1], physicsClientId=world.client
    )
    points = p.getClosestPoints(world.body, world.pusher, 0.01, physicsClientId=world.client)
    assert min(cp[8] for cp in points) == pytest.approx(gap, abs=5e-5)


def test_sticking_pushes_follow_the_limit_surface_model():
    """Off-centre sticking pushes on a uniform box: pybullet within 1.5x of the ellipsoidal model.

    Measured at 1.2x (docs/simulator.md); the teleported pusher this replaced gave 1.7x.
    """
    from pushbot.bench.sim import limit_surface_agreement
    from sim_backend.planar import DATASET_SETTINGS

    result = limit_surface_agreement(DATASET_SETTINGS)
    assert result["mean_translation_error_mm"] < 2.5
    assert result["mean_rotation_error_deg"] < 2.5
    for push in result["pushes"]:
        sim, model = push["sim"][2], push["model"][2]
        if abs(model) > 3.0:
            assert np.sign(sim) == np.sign(model)
            assert abs(sim) < 1.5 * abs(model) + 1.0


def crescent(vertices: int = 47) -> np.ndarray:
    """A concave crescent: a 6 cm disc less a 4.8 cm one 3 cm to its left, CCW."""
    n_outer = vertices // 2 + 1
    outer = np.linspace(math.radians(-122), math.radians(122), n_outer)
    inner = np.linspace(math.radians(90), math.radians(-90), vertices - n_outer)
    return np.vstack([0.06 * np.c_[np.cos(outer), np.sin(outer)],
                      [-0.03, 0.0] + 0.048 * np.c_[np.cos(inner), np.sin(inner)]])  # fmt: skip


def traced_outline(name: str, vertices: int = 200) -> np.ndarray:
    """A library shape's outline as perception would trace it: rendered into a fine mask, its
    pixel contour followed, `vertices` points along it (metres, CCW)."""
    import cv2

    from pushbot_base.topdown import pixel_to_world

    size, mpp = 600, 0.0004
    mask = rasterize_polygon(get_shape(name).vertices, mpp, size)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contour = max(contours, key=cv2.contourArea).reshape(-1, 2)
    picked = contour[np.linspace(0, len(contour), vertices, endpoint=False).astype(int)]
    outline = pixel_to_world(picked[:, ::-1].astype(float), mpp, size)
    return outline if Polygon(outline).exterior.is_ccw else outline[::-1]


def _surface_errors(world: PushWorld, outline: np.ndarray, samples: int = 60) -> np.ndarray:
    """How far the collision surface is from the outline where the pusher meets it: the pusher
    placed 2 mm off the outline at evenly spread points, its distance to the object as pybullet
    finds it against the exact distance to the polygon (m)."""
    from sim_backend.geometry import perimeter_points

    r = world.settings.pusher_radius
    points, inward = perimeter_points(outline, (np.arange(samples) + 0.5) / samples)
    exterior = Polygon(outline).exterior
    errors = []
    for point, n in zip(points, inward, strict=True):
        centre = point - n * (r + 0.002)
        p.resetBasePositionAndOrientation(world.pusher, [*centre, world.push_height],
                                          [0, 0, 0, 1], physicsClientId=world.client)  # fmt: skip
        found = p.getClosestPoints(world.body, world.pusher, 0.02, physicsClientId=world.client)
        exact = exterior.distance(shapely.geometry.Point(centre)) - r
        errors.append(min(c[8] for c in found) - exact)
    return np.array(errors)


@pytest.mark.parametrize("outline", [crescent(47), traced_outline("star5_12", 200)],
                         ids=["crescent-47", "traced-star-200"])  # fmt: skip
def test_many_vertex_concave_outlines_simulate_as_drawn(world, outline):
    """No limit on convex pieces (pybullet keeps only 16 shapes in a shape array): the 47-vertex
    crescent needs more than 13 pieces, the traced star 200 vertices."""
    from sim_backend.geometry import validate_polygon

    outline = validate_polygon("outline", outline)
    assert len(convex_split(outline)) > 13 or len(outline) >= 200
    world.load_object(outline, props())
    world.set_pose(np.zeros(3))
    size, mpp = 200, 0.0008
    drawn, rendered = rasterize_polygon(outline, mpp, size), _rendered_mask(world, size, mpp)
    assert np.logical_and(rendered, drawn).sum() / np.logical_or(rendered, drawn).sum() > 0.95
    assert np.abs(_surface_errors(world, outline)).max() < 0.0005  # the pieces, within 0.5 mm
    # a push on the outer side, at the middle of the first edge
    contact = outline[:2].mean(axis=0)
    edge = outline[1] - outline[0]
    normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # inward for a CCW polygon
    out = world.push_from_rest(0.0, contact, normal, 0.0, 0.03)
    assert 0.005 < np.linalg.norm(out.delta[:2]) < 0.04 and not out.tipped
