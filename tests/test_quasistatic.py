"""Physics checks of the quasi-static ellipsoidal-limit-surface pushing reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.errors import InvalidInputError
from sim_backend.quasistatic import (
    contact_motion,
    grid_points,
    limit_surface_points,
    limit_surface_uniform,
    mean_distance,
    quasistatic_push,
)

# A 10 x 8 cm box centred on its object-frame origin, pushed on its -x face (inward normal +x).
BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
NORMAL = (1.0, 0.0)
MASS, MU_S = 0.2, 0.5
F_MAX, M_MAX = limit_surface_uniform(BOX, MU_S, MASS)
C = M_MAX / F_MAX
SQUARE_MEAN_DISTANCE = (math.sqrt(2.0) + math.log(1.0 + math.sqrt(2.0))) / 6.0  # x side a


def push(contact_y: float, angle: float, mu_contact: float = 0.5, **kwargs) -> dict:
    """Push the box at (-0.05, contact_y) for 3 cm."""
    return quasistatic_push(
        BOX, (-0.05, contact_y), NORMAL, angle, 0.03, mu_contact, F_MAX, M_MAX, **kwargs
    )


def square(side: float) -> np.ndarray:
    """Counter-clockwise square of the given side centred on the origin."""
    h = side / 2
    return np.array([[-h, -h], [h, -h], [h, h], [-h, h]])


def test_square_m_max_matches_known_result() -> None:
    side, mu, mass, g = 0.1, 0.4, 0.3, 9.81
    f_max, m_max = limit_surface_uniform(square(side), mu, mass, g)
    assert f_max == pytest.approx(mu * mass * g)
    assert m_max == pytest.approx(mu * mass * g * side * SQUARE_MEAN_DISTANCE, rel=5e-3)
    assert SQUARE_MEAN_DISTANCE == pytest.approx(0.3826, abs=1e-4)
    _, m_grid = limit_surface_uniform(square(side), mu, mass, g, grid=200)
    assert m_grid == pytest.approx(m_max, rel=5e-3)


def test_exact_mean_distance_agrees_with_grid_for_concave_and_outside_points() -> None:
    l_shape = np.array([[0, 0], [0.1, 0], [0.1, 0.04], [0.04, 0.04], [0.04, 0.1], [0, 0.1]])
    for point in [(0.03, 0.03), (0.2, -0.1), (0.07, 0.07)]:  # inside, far outside, in the notch
        pts = grid_points(l_shape, 400)
        sampled = float(np.mean(np.hypot(*(pts - point).T)))
        assert mean_distance(l_shape, point) == pytest.approx(sampled, rel=1e-3)


def test_discrete_grids_converge_to_uniform() -> None:
    side = 0.08
    _, m_uniform = limit_surface_uniform(square(side), MU_S, MASS)
    errors = {}
    for n in (3, 8):
        pts = grid_points(square(side), n)
        assert len(pts) == n * n
        f_max, m_max = limit_surface_points(pts, np.full(n * n, 1.0 / n**2), MU_S, MASS)
        assert f_max == pytest.approx(F_MAX)
        errors[n] = abs(m_max / m_uniform - 1.0)
    # 3x3 cell centres: mean distance (4 + 4√2) a / 27 ≈ 0.3577 a, 6.5 % below uniform.
    assert errors[3] == pytest.approx(1 - (4 + 4 * math.sqrt(2)) / 27 / SQUARE_MEAN_DISTANCE)
    assert errors[3] < 0.10
    assert errors[8] < 0.01


def test_points_reject_weights_not_summing_to_one() -> None:
    with pytest.raises(InvalidInputError):
        limit_surface_points([(0, 0), (1, 0)], [0.5, 0.6], MU_S, MASS)


def test_centred_normal_push_translates_straight() -> None:
    out = push(0.0, 0.0)
    dx, dy, dtheta = out["delta_object"]
    assert dx == pytest.approx(0.03, abs=1e-9)
    assert dy == pytest.approx(0.0, abs=1e-9)
    assert dtheta == pytest.approx(0.0, abs=1e-9)
    assert out["sticking"] and not out["left_edge"]


@pytest.mark.parametrize(("offset", "angle", "mu_c"), [(0.02, 0.3, 0.5), (0.015, 0.6, 0.2)])
def test_mirror_symmetry(offset: float, angle: float, mu_c: float) -> None:
    up, down = push(offset, angle, mu_c), push(-offset, -angle, mu_c)
    assert up["sticking"] == down["sticking"]
    dx_u, dy_u, dth_u = up["delta_object"]
    dx_d, dy_d, dth_d = down["delta_object"]
    assert abs(dth_u) > 0.05  # a real rotation, so the check is not trivially 0 == -0
    assert dx_d == pytest.approx(dx_u, abs=1e-12)
    assert dy_d == pytest.approx(-dy_u, abs=1e-12)
    assert dth_d == pytest.approx(-dth_u, abs=1e-12)


def test_off_centre_normal_push_rotates_away_clockwise() -> None:
    out = push(0.02, 0.0, mu_contact=1.0)
    dx, _, dtheta = out["delta_object"]
    assert dtheta < -0.1  # +y part of the -x face pushed along +x: clockwise
    assert 0.0 < dx < 0.03


def lynch_normal_push_twist(px: float, py: float, c: float) -> np.ndarray:
    """Closed form for a sticking push along +x at (px, py) about the pressure centre, unit speed.

    With c = m_max / f_max the twist at the pressure centre is (c² + px², px·py, -py) / D,
    D = c² + px² + py² (A = I + q qᵀ / c², q = (-py, px), inverted with Sherman-Morrison).
    """
    return np.array([c**2 + px**2, px * py, -py]) / (c**2 + px**2 + py**2)


@pytest.mark.parametrize("py", [0.03, 0.01, -0.025])
def test_sticking_twist_matches_lynch_closed_form(py: float) -> None:
    px = -0.05
    motion = contact_motion((px, py), NORMAL, (1.0, 0.0), 1.0, C)
    assert motion.sticking
    np.testing.assert_allclose(motion.twist, lynch_normal_push_twist(px, py, C), atol=1e-12)
    np.testing.assert_allclose(motion.contact_velocity, (1.0, 0.0), atol=1e-12)
    # The first infinitesimal step of a whole push (pressure centre at the origin) agrees.
    step = 1e-5
    out = quasistatic_push(BOX, (px, py), NORMAL, 0.0, step, 1.0, F_MAX, M_MAX, steps=1)
    np.testing.assert_allclose(
        out["delta_object"], step * lynch_normal_push_twist(px, py, C), rtol=1e-4, atol=1e-12
    )


def test_stick_slip_threshold_of_centred_angled_push() -> None:
    # Centred at r = (-h, 0): A = diag(1, 1 + h²/c²), so F's angle is atan(tan α / (1 + h²/c²)).
    angle, h = 0.5, 0.05
    mu_threshold = math.tan(angle) / (1.0 + h**2 / C**2)
    v = (math.cos(angle), math.sin(angle))
    assert contact_motion((-h, 0.0), NORMAL, v, 1.01 * mu_threshold, C).sticking
    assert not contact_motion((-h, 0.0), NORMAL, v, 0.99 * mu_threshold, C).sticking


@pytest.mark.parametrize(("py", "angle"), [(0.0, 0.8), (0.02, -0.9), (-0.03, 0.4)])
def test_sliding_force_on_cone_edge_opposing_relative_slip(py: float, angle: float) -> None:
    mu_c = 0.1
    v = np.array([math.cos(angle), math.sin(angle)])
    motion = contact_motion((-0.05, py), NORMAL, v, mu_c, C)
    assert not motion.sticking
    f_n, f_t = motion.force
    assert f_n > 0 and abs(f_t) == pytest.approx(mu_c * f_n)
    assert motion.contact_velocity[0] == pytest.approx(v[0])  # normal velocities match
    slip_of_pusher = v[1] - motion.contact_velocity[1]
    assert slip_of_pusher * f_t > 0  # friction drags the object along the pusher's slip


def test_frictionless_angled_push_moves_along_normal() -> None:
    out = push(0.0, math.pi / 4, mu_contact=1e-6)
    dx, dy, dtheta = out["delta_object"]
    assert not out["sticking"] and not out["left_edge"]
    # The push direction has dy/dx = 1; the object moves essentially along the normal (+x).
    assert abs(dy) < 0.05 * dx
    assert dx == pytest.approx(0.03 * math.cos(math.pi / 4), rel=0.15)
    # The contact slid up the edge by about the tangential pusher travel.
    assert out["contact_after"][1] > 0.5 * 0.03 * math.sin(math.pi / 4)
    short = quasistatic_push(BOX, (-0.05, 0.0), NORMAL, math.pi / 4, 1e-3, 1e-6, F_MAX, M_MAX)
    sdx, sdy, sdth = short["delta_object"]
    assert sdx == pytest.approx(1e-3 * math.cos(math.pi / 4), rel=1e-3)
    assert abs(sdy) < 1e-3 * sdx and abs(sdth) < 1e-3


def test_contact_leaving_the_edge_stops_the_push() -> None:
    out = push(0.035, 1.0, mu_contact=0.01)
    assert out["left_edge"] and not out["sticking"]
    assert 0.0 < out["pushed_length"] < 0.03
    assert out["contact_after"][1] <= 0.04


def test_outcome_is_independent_of_the_start_pose() -> None:
    ref = push(0.015, 0.4, mu_contact=0.2)
    moved = push(0.015, 0.4, mu_contact=0.2, pose0=(0.3, -0.2, 2.1))
    np.testing.assert_allclose(moved["delta_object"], ref["delta_object"], atol=1e-12)
    start = np.array(moved["pusher_start_world"])
    end = np.array(moved["pusher_end_world"])
    np.testing.assert_allclose(np.linalg.norm(end - start), 0.03, rtol=1e-9)
    heading = math.atan2(*(end - start)[::-1])
    assert heading == pytest.approx(2.1 + 0.4)


def test_pressure_centre_offset_rotates_about_it() -> None:
    # Centred on the edge but the pressure centre 1 cm above: the push passes below it (CCW).
    out = push(0.0, 0.0, mu_contact=1.0, cop=(0.0, 0.01))
    assert out["delta_object"][2] > 0.01


def test_pusher_radius_offsets_the_start_outside_the_edge() -> None:
    out = push(0.0, 0.0, pusher_radius=0.00475)
    assert out["pusher_start_world"] == pytest.approx((-0.05475, 0.0))


def test_rejects_contact_off_the_polygon_and_backward_pushes() -> None:
    with pytest.raises(InvalidInputError):
        quasistatic_push(BOX, (-0.04, 0.0), NORMAL, 0.0, 0.03, 0.5, F_MAX, M_MAX)
    with pytest.raises(InvalidInputError):
        quasistatic_push(BOX, (-0.05, 0.0), (-1.0, 0.0), 0.0, 0.03, 0.5, F_MAX, M_MAX)
    with pytest.raises(InvalidInputError):
        push(0.0, 2.0)
