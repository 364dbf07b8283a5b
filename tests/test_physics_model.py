"""The `physics` model: batched quasi-static pushes, identification from priors, bad priors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from hardware.errors import InvalidInputError
from pushbot.errors import CheckpointError
from pushbot.model.loader import load_predictor
from pushbot.model.physics import fit_mechanics, predict_mechanics
from pushbot.model.predictors import PhysicsPredictor
from pushbot.model.registry import REFERENCES
from pushbot.model.training import to_torch
from pushbot.model.tuples import PRIORS, collate, read_shard, select_shards, shard_tuples
from sim_backend.geometry import perimeter_points, pusher_path, rasterize_polygon
from sim_backend.quasistatic import quasistatic_push
from sim_backend.quasistatic_batch import closest_points, rollout
from sim_backend.shapes import get_shape

BOX = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
RADIUS = 0.00475


def box_pushes(radius: float, offsets=(-0.03, 0.0, 0.02), angles=(-40, 0, 20)):
    """Pushes on the bottom edge, pusher touching at the start."""
    rows = []
    for off in offsets:
        for deg in angles:
            a = math.radians(deg)
            contact = np.array([off, -0.04])
            start = contact - np.array([0.0, radius])
            rows.append((contact, a, start, np.array([-math.sin(a), math.cos(a)])))
    return rows


def test_rollout_follows_the_scalar_reference_on_sticking_and_sliding_pushes():
    cop, mu, c, radius = np.array([0.01, 0.005]), 0.5, 0.03, 3e-4
    rows = box_pushes(radius)
    ref = [quasistatic_push(BOX, p, (0, 1), a, 0.03, mu, 1.0, c, cop=cop, steps=300,
                            pusher_radius=radius) for p, a, _, _ in rows]  # fmt: skip
    assert {r["sticking"] for r in ref} == {True, False}  # both regimes are covered
    starts = np.array([s for _, _, s, _ in rows])
    ends = np.array([s + d * r["pushed_length"] for (_, _, s, d), r in zip(rows, ref, strict=True)])
    out, contact = rollout(BOX, starts, ends, cop, mu, c, radius, steps=64)
    err = out - np.array([r["delta_object"] for r in ref])
    assert np.max(np.hypot(err[:, 0], err[:, 1])) < 1e-4  # 0.1 mm
    assert np.degrees(np.max(np.abs(err[:, 2]))) < 0.1
    assert np.all(contact > 0.95)


def test_a_contact_that_slides_off_its_edge_carries_on_onto_the_next():
    """On a 16-gon pushed at -60° with little friction, the contact slides across vertices: the
    point-pusher reference stops at the first one, the disk pusher keeps pushing the next edges
    and never sinks into the object."""
    k = 16
    a = np.linspace(0, 2 * np.pi, k, endpoint=False) - np.pi / 2 - np.pi / k
    poly = 0.05 * np.c_[np.cos(a), np.sin(a)]
    contact, normal = (poly[0] + poly[1]) / 2, np.array([0.0, 1.0])
    angle, mu, c = -math.pi / 3, 0.1, 0.03
    ref = quasistatic_push(poly, contact, normal, angle, 0.03, mu, 1.0, c, pusher_radius=RADIUS)
    assert ref["left_edge"] and ref["pushed_length"] < 0.02
    direction = np.array([-math.sin(angle), math.cos(angle)])
    start = contact - normal * RADIUS
    end = start + 0.03 * direction
    out, in_contact = rollout(poly, start[None], end[None], np.zeros(2), mu, c, RADIUS)
    assert in_contact[0] > 0.9
    assert out[0, 1] > ref["delta_object"][1] + 0.001 and out[0, 2] > ref["delta_object"][2]
    # the pusher's end, seen from the moved object, is outside it by about its radius
    x, y, th = out[0]
    local = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]]) @ (end - [x, y])
    _, dist = closest_points(poly, local[None])
    assert dist[0] > RADIUS - 5e-4


def test_a_pusher_that_misses_moves_nothing():
    start = np.array([[0.2, -0.1]])
    out, contact = rollout(BOX, start, start + [[0.0, 0.03]], np.zeros(2), 0.5, 0.03, RADIUS)
    assert np.allclose(out, 0.0) and contact[0] == 0.0


def synthetic_priors(vertices, cop, mu, c, count, seed):
    rng = np.random.default_rng(seed)
    contacts, normals = perimeter_points(vertices, rng.uniform(0, 1, count))
    starts, ends = pusher_path(contacts, normals, np.radians(rng.uniform(-60, 60, count)), 0.03,
                               RADIUS, 0.001)  # fmt: skip
    out, _ = rollout(vertices, starts, ends, cop, mu, c, RADIUS)
    return starts, ends, out


def test_the_fit_identifies_the_mechanics_that_made_the_priors():
    shape = get_shape("l_shape_12x9")
    vertices = shape.vertices - shape.vertices.mean(0)
    cop, mu, c = np.array([0.012, -0.008]), 0.6, 0.025
    starts, ends, outcomes = synthetic_priors(vertices, cop, mu, c, 12, seed=1)
    fit = fit_mechanics(vertices, starts, ends, outcomes)
    assert np.hypot(*(fit.cop - cop)) < 0.003
    assert abs(fit.mu_contact - mu) < 0.15 and abs(fit.c - c) / c < 0.15
    test_starts, test_ends, truth = synthetic_priors(vertices, cop, mu, c, 18, seed=2)
    mean, std = predict_mechanics(fit, test_starts, test_ends)
    err = mean - truth
    assert np.mean(np.hypot(err[:, 0], err[:, 1])) < 5e-4
    assert np.degrees(np.mean(np.abs(err[:, 2]))) < 0.5
    assert np.all(std > 0) and np.all(np.isfinite(std))
    params = fit.as_dict()
    assert set(params) >= {"pressure_centre_m", "mu_contact", "limit_surface_c_m"}


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("two", "needs at least 3 prior pushes, got 2"),
        ("one_point", "all start within"),
        ("still", "moved the object"),
        ("nan", "NaN"),
    ],
)
def test_priors_that_cannot_identify_the_object_are_refused_in_one_line(case, message):
    starts, ends, outcomes = synthetic_priors(BOX, np.zeros(2), 0.5, 0.03, 12, seed=3)
    if case == "two":
        starts, ends, outcomes = starts[:2], ends[:2], outcomes[:2]
    elif case == "one_point":
        starts, ends = np.repeat(starts[:1], 12, 0), np.repeat(ends[:1], 12, 0)
    elif case == "still":
        outcomes = np.zeros_like(outcomes)
    else:
        outcomes[3, 1] = np.nan
    with pytest.raises(InvalidInputError) as err:
        fit_mechanics(BOX, starts, ends, outcomes)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_physics_predictor_answers_in_the_planners_frame():
    """Mask and priors as the planner gives them (mask centred on the frame's origin)."""
    from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL

    vertices = BOX + np.array([0.004, -0.002])  # the object a little off the mask's centre
    mask = rasterize_polygon(vertices, METRES_PER_PIXEL, MASK_SIZE)
    cop, mu, c = np.array([0.004, -0.002]), 0.5, 0.03  # at the box's centre
    starts, ends, outcomes = synthetic_priors(vertices, cop, mu, c, 12, seed=4)
    predictor = load_predictor("physics")
    assert isinstance(predictor, PhysicsPredictor) and predictor.identified() is None
    predictor.set_object(mask, METRES_PER_PIXEL, starts, ends, outcomes)
    test_starts, test_ends, truth = synthetic_priors(vertices, cop, mu, c, 18, seed=5)
    mean, std = predictor.predict(test_starts, test_ends)
    err = mean - truth  # the origin here is the box's centre, as is the mask's centroid
    assert np.mean(np.hypot(err[:, 0], err[:, 1])) < 0.0015  # the mask's 3 mm pixels
    assert np.degrees(np.mean(np.abs(err[:, 2]))) < 1.5
    identified = predictor.identified()
    assert np.hypot(*(np.array(identified["pressure_centre_m"]) - cop)) < 0.006


def test_physics_as_a_reference_beats_nearest_neighbour_on_simulated_tuples(tiny_dataset: Path):
    shape, config, path = select_shards(tiny_dataset, "all")[0]
    tuples = shard_tuples(read_shard(path), 4, np.random.default_rng(0), _rep())
    batch = to_torch(collate(tuples), _unit(), torch.device("cpu"))
    truth = batch["outcomes"][:, PRIORS:]
    errors = {}
    for name in ("physics", "knn"):
        mean, _, aux = REFERENCES[name](batch, PRIORS)
        errors[name] = float(torch.linalg.vector_norm((mean - truth)[..., :2], dim=-1).mean())
    assert errors["physics"] < 0.6 * errors["knn"], errors
    fresh = REFERENCES["physics"](batch, PRIORS)
    assert aux == {} and set(fresh[2]) == {"cop", "mu_contact", "limit_surface_c"}
    # fits made once and carried by the tuples (as the evaluation shares them) read the same
    from pushbot.model.physics_features import attach_physics

    attach_physics(tuples)
    carried = REFERENCES["physics"](to_torch(collate(tuples), _unit(), torch.device("cpu")),
                                    PRIORS)  # fmt: skip
    for a, b in zip(fresh[:2], carried[:2], strict=True):
        assert torch.allclose(a, b, atol=1e-5)
    assert torch.allclose(fresh[2]["cop"], carried[2]["cop"], atol=1e-6)


def test_a_checkpoint_of_another_model_or_a_checkpoint_for_physics_is_refused(tiny_checkpoint):
    with pytest.raises(CheckpointError, match="holds model 'anp', not 'pushnet'"):
        load_predictor("pushnet", tiny_checkpoint)
    with pytest.raises(InvalidInputError, match="takes no checkpoint"):
        load_predictor("physics", tiny_checkpoint)


def _rep():
    from pushbot.model.representation import RepresentationConfig

    return RepresentationConfig()


def _unit():
    from pushbot.eval.prediction import REFERENCE_NORMALISATION

    return REFERENCE_NORMALISATION
