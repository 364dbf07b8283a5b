"""The planner of §4.3: the cost of Eqs. 6-9, efficient actions, sampling, and whole trials in
the pybullet stand-in with the shipped checkpoint."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from calibration.outline import mask_contour
from hardware.errors import InvalidInputError
from pushbot.model.affordance import AffordancePredictor
from pushbot.planning.planner import (
    AffordanceMap,
    PlannerConfig,
    choose,
    costs,
    efficient_actions,
    rotate_std,
    rotation,
    set_outcomes,
)
from pushbot.planning.sim_table import SimTable
from pushbot.planning.trial import collect_priors, run_trial
from sim_backend.errors import SimulationError
from sim_backend.geometry import rasterize_polygon
from sim_backend.planar import DATASET_SETTINGS
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape


def hand_made_map(mean: list[list[float]], std: list[list[float]] | None = None) -> AffordanceMap:
    n = len(mean)
    contacts = np.array([[0.01 * i, -0.05] for i in range(n)])
    normals = np.tile([0.0, 1.0], (n, 1))
    amap = AffordanceMap(contacts, normals, np.zeros(n), np.array(mean, float),
                         np.array(std or [[0.001, 0.001, 0.01]] * n, float), np.arange(n),
                         np.zeros((n, 2)), np.zeros((n, 2)))  # fmt: skip
    return amap


def test_cost_is_eq_6_with_eqs_7_to_9():
    amap = hand_made_map([[0.02, 0.0, 0.0], [0.0, 0.02, 0.3], [0.014, 0.014, -0.2]])
    pose, target = np.array([0.0, 0.0, 0.0]), np.array([0.1, 0.0])
    phi = costs(amap, pose, target)
    v_p = amap.mean[:, :2]
    mean_translation = np.linalg.norm(v_p, axis=1).mean()
    best = 0  # Eq. 7: the action most along the required displacement
    for i in range(3):
        v_d_after = target - v_p[i]  # Eq. 8
        c, s = math.cos(amap.mean[i, 2]), math.sin(amap.mean[i, 2])
        v_p_after = np.array([[c, -s], [s, c]]) @ v_p[best]  # Eq. 9
        cosine = v_d_after @ v_p_after / np.linalg.norm(v_d_after) / np.linalg.norm(v_p_after)
        assert phi[i] == pytest.approx(np.linalg.norm(v_d_after) / mean_translation - cosine)
    baseline = costs(amap, pose, target, "baseline")
    assert baseline == pytest.approx(np.linalg.norm(target - v_p, axis=1) / mean_translation)
    assert int(np.argmin(phi)) == 0  # pushing straight at the target, without turning, wins


def test_a_rotated_std_is_that_of_the_rotated_gaussian():
    # σ = (1, 1) is isotropic: any rotation leaves it (1, 1); the old code gave √2 and 0
    assert np.allclose(rotate_std(np.array([1.0, 1.0]), rotation(math.pi / 4)), [1.0, 1.0])
    # σ = (1, 0) at 45°: half the variance on each axis
    assert np.allclose(rotate_std(np.array([1.0, 0.0]), rotation(math.pi / 4)), [0.5**0.5] * 2)
    # against samples of a rotated diagonal Gaussian
    rng = np.random.default_rng(0)
    R = rotation(0.7)
    samples = (rng.normal(size=(200_000, 2)) * [0.02, 0.005]) @ R.T
    assert np.allclose(rotate_std(np.array([0.02, 0.005]), R), samples.std(0), rtol=0.01)
    # the map does it the same way when outcomes arrive in table axes
    amap = hand_made_map([[0.01, 0.0, 0.0]] * 2)
    amap.theta = math.pi / 4
    set_outcomes(amap, amap.mean.copy(), np.array([[1.0, 1.0, 0.1], [1.0, 0.0, 0.1]]),
                 table_axes=True)  # fmt: skip
    assert np.allclose(amap.std[:, :2], [[1.0, 1.0], [0.5**0.5, 0.5**0.5]])


def test_predictions_turn_with_the_object():
    amap = hand_made_map([[0.02, 0.0, 0.0], [0.0, 0.02, 0.0]])
    target = np.array([0.0, 0.1])
    # turned by 90°, the object's +x push now moves it along table +y: action 0 is best
    assert int(np.argmin(costs(amap, np.array([0.0, 0.0, math.pi / 2]), target))) == 0
    assert int(np.argmin(costs(amap, np.array([0.0, 0.0, 0.0]), target))) == 1


def test_efficient_actions_rank_and_suppress_duplicates():
    mean = [[0.03, 0.0, 0.0], [0.029, 0.0, 0.0], [0.001, 0.0, 0.0], [0.02, 0.0, 0.0]]
    std = [[0.002, 0.002, 0.01], [0.001, 0.001, 0.01], [0.001, 0.001, 0.01], [0.004, 0.004, 0.01]]
    amap = hand_made_map(mean, std)
    amap.contacts[1] = amap.contacts[0] + [0.002, 0.0]  # a near-duplicate of action 0
    amap.contacts[3] = [0.1, -0.05]
    kept = efficient_actions(amap, PlannerConfig(candidates=3))
    # top 3 by translation: 0, 1, 3; by uncertainty 1 first; 0 is 1's duplicate
    assert list(kept) == [1, 3]


def test_choose_samples_from_the_top_k_and_favours_certainty():
    mean = [[0.02, 0.0, 0.0]] * 6 + [[-0.02, 0.0, 0.0]] * 4
    std = [[0.001, 0.001, 0.01]] * 3 + [[0.004, 0.004, 0.01]] * 3 + [[0.001, 0.001, 0.01]] * 4
    amap = hand_made_map(mean, std)
    rng = np.random.default_rng(0)
    picks = [choose(amap, np.zeros(3), np.array([0.1, 0.0]), rng) for _ in range(2000)]
    assert set(picks) <= set(range(6))  # never the 4 pushing away
    certain = sum(p < 3 for p in picks)
    assert certain > 1200  # the three certain ones are chosen more often


def test_mask_contour_is_counter_clockwise_on_the_outline():
    vertices = get_shape("l_shape_18x8").vertices + [0.1, -0.05]
    mask = rasterize_polygon(vertices, 0.003, 224, (0.1, -0.05))
    polygon = mask_contour(mask, 0.003, (0.1, -0.05))
    x, y = polygon[:, 0], polygon[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area > 0 and area == pytest.approx(mask.sum() * 0.003**2, rel=0.1)
    low, high = vertices.min(axis=0) - 0.003, vertices.max(axis=0) + 0.003
    assert np.all(polygon >= low) and np.all(polygon <= high)


def test_prior_pushes_near_the_workspace_edge_turn_inward():
    from pushbot.planning.trial import View, plan_prior
    from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL

    centre = (0.50, 0.0)  # the object 5 cm from the box's +x edge (x up to 0.55)
    vertices = get_shape("rect_10x8").vertices + centre
    mask = rasterize_polygon(vertices, METRES_PER_PIXEL, MASK_SIZE, centre)
    view = View(mask, centre, np.array([*centre, 0.0]))
    box = ((0.0, -0.3), (0.55, 0.3))
    free, kept = [], []
    for seed in range(60):
        for out, keep in ((free, None), (kept, box)):
            prior = plan_prior(view, np.random.default_rng(seed), keep)
            out.append((prior.end - prior.start)[0])
    # without the box about a third of the pushes drive it towards +x; with it none does
    assert sum(dx > 0.005 for dx in free) > 10
    assert not any(dx > 0.0 for dx in kept)
    # in the middle of the box the draw is the paper's, unchanged
    middle = View(rasterize_polygon(get_shape("rect_10x8").vertices + (0.2, 0.0),
                                    METRES_PER_PIXEL, MASK_SIZE, (0.2, 0.0)),
                  (0.2, 0.0), np.array([0.2, 0.0, 0.0]))  # fmt: skip
    for seed in range(10):
        a = plan_prior(middle, np.random.default_rng(seed))
        b = plan_prior(middle, np.random.default_rng(seed), box)
        assert np.allclose(a.start, b.start) and np.allclose(a.end, b.end)


@pytest.fixture(scope="module")
def predictor():
    return AffordancePredictor.from_checkpoint()


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "update"), [("proposed", False), ("baseline", False),
                                              ("proposed", True)])  # fmt: skip
def test_a_planning_trial_in_the_simulator_reaches_its_target(predictor, kind, update):
    shape = get_shape("rect_10x8")
    props = draw_configurations(shape.vertices, shape.name, 0)[2]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.3]))
    rng = np.random.default_rng(1)
    target = np.array([0.3 * math.cos(2.0), 0.3 * math.sin(2.0)])  # 300 mm away
    result = run_trial(table, predictor, target, rng, kind, update_priors=update)
    final = table.observe().pose
    table.close()
    assert result.success and 1 <= result.pushes <= 14
    assert np.linalg.norm(final[:2] - target) < 0.03  # measured on the table, not believed
    assert result.accumulated_movement_m > 0.2 and len(result.path) == result.pushes


def test_every_planner_starts_from_the_same_priors_in_the_final_pose_frame():
    """Same seed, same physics: identical priors, 3 cm pushes with plausible outcomes."""
    shape = get_shape("rect_18x5")
    props = draw_configurations(shape.vertices, shape.name, 0)[1]
    runs = []
    for _ in range(2):
        table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.4]))
        runs.append(collect_priors(table, np.random.default_rng(7)))
        table.close()
    a, b = runs
    for key in ("starts", "ends", "outcomes"):
        assert a[key].shape == (12, 2 if key != "outcomes" else 3)
        np.testing.assert_allclose(a[key], b[key], atol=1e-9)
    assert np.allclose(a["view"].pose, b["view"].pose)
    lengths = np.linalg.norm(a["ends"] - a["starts"], axis=1)
    assert np.all((lengths > 0.03) & (lengths < 0.033))  # 3 cm pushes (+ the pusher's offset)
    moved = np.linalg.norm(a["outcomes"][:, :2], axis=1)
    assert moved.max() < 0.1 and np.median(moved) > 0.005  # the object moved, not flew


def test_an_object_that_tips_over_ends_the_trial(predictor):
    """Without the tip stops this light object, its centre of mass near an edge, tips over."""
    shape = get_shape("rect_10x8")
    # light, its CoM (45, 30) mm: 5 mm from the +x edge, on μ_s 0.8
    props = draw_configurations(shape.vertices, shape.name, 0)[23]
    no_stops = replace(DATASET_SETTINGS, tip_stop_gap=None)
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.3]), no_stops)
    with pytest.raises(SimulationError, match="tipped over"):
        run_trial(table, predictor, np.array([-0.12, 0.27]), np.random.default_rng(3))
    assert table.tilt_deg() > 10
    table.close()
    # the dataset's setting: the same trial stays planar
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.3]))
    result = run_trial(table, predictor, np.array([-0.12, 0.27]), np.random.default_rng(3))
    assert not result.tipped and table.tilt_deg() < 10
    table.close()


@pytest.mark.slow
def test_the_oracle_plans_on_true_outcomes(predictor):
    shape = get_shape("rect_18x5")
    props = draw_configurations(shape.vertices, shape.name, 1)[0]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.0]))
    result = run_trial(table, predictor, np.array([0.0, 0.3]), np.random.default_rng(0), "oracle")
    table.close()
    # one stochastic trial: from 300 mm to (nearly) within the 3 cm success radius
    assert result.final_distance_m < 0.05 and result.pushes <= 14
    with pytest.raises(InvalidInputError, match="unknown planner"):
        run_trial(table, predictor, np.zeros(2), np.random.default_rng(0), "magic")


@pytest.mark.slow
def test_a_trial_through_the_rigs_hardware_interfaces(predictor):
    """Priors and pushes through the safety layer on the simulated arm, poses from the eye-in-hand
    camera and perception: the object really ends within 3 cm of its target."""
    from pathlib import Path

    from pushbot.planning.rig_table import RigTable
    from pushbot.rig.build import build_rig

    rig = build_rig(Path(__file__).resolve().parents[1] / "configs" / "sim.yaml")
    targets = []
    with rig:
        table = RigTable(rig)

        def target(pose: np.ndarray) -> np.ndarray:
            targets.append(pose[:2] + np.array([0.05, 0.05]))
            return targets[-1]

        result = run_trial(table, predictor, target, np.random.default_rng(0))
        truth = rig.scene.object_pose()
        centroid = truth[:2]  # rect_10x8: its centroid is its reference point
    assert result.success
    assert np.linalg.norm(centroid - targets[0]) < 0.03 + 0.003  # + perception's error


def test_a_trial_with_the_physics_model_reaches_its_target_and_knows_the_pressure_centre():
    """The identified pressure centre, shown where it is on the object now, lies near the true
    centre of mass (table frame), with μ_c and c and their stds."""
    from pushbot.model.loader import load_predictor
    from pushbot.planning.trial import Trial

    shape = get_shape("l_shape_18x8")
    props = draw_configurations(shape.vertices, shape.name, 0)[3]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.7]))
    rng = np.random.default_rng(2)
    target = np.array([0.3 * math.cos(-1.0), 0.3 * math.sin(-1.0)])
    trial = Trial(table, load_predictor("physics"), collect_priors(table, rng), target, rng)
    while not trial.done:
        trial.execute(trial.plan())
        pose = table.world.pose()  # the object frame's true pose
        c, s = math.cos(pose[2]), math.sin(pose[2])
        com = pose[:2] + np.array([[c, -s], [s, c]]) @ [props.com_x, props.com_y]
        found = trial.mechanics()
        assert np.linalg.norm(np.array(found["pressure_centre_m"]) - com) < 0.015
    table.close()
    assert trial.success
    assert found["mu_contact"] > 0 and found["mu_contact_std"] >= 0
    assert 0.005 < found["limit_surface_c_m"] < 0.2 and len(found["pressure_centre_std_m"]) == 2


def test_the_plan_leaves_out_pushes_the_table_says_are_blocked():
    """A table that knows of other objects (`blocked`) has the pushes that would hit them left
    out of the plan; with every push blocked the plan is refused."""
    from pushbot.errors import PathBlockedError
    from pushbot.model.loader import load_predictor
    from pushbot.planning.trial import Trial

    shape = get_shape("rect_10x8")
    props = draw_configurations(shape.vertices, shape.name, 0)[0]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.0]))
    rng = np.random.default_rng(3)
    trial = Trial(table, load_predictor("physics"), collect_priors(table, rng),
                  np.array([0.3, 0.0]), rng)  # fmt: skip
    free = trial.plan()
    # a neighbour on the target's side: every push that moves the object towards +x is blocked
    table.blocked = lambda starts, ends, turns=None: (ends - starts)[:, 0] > 0
    starts, ends = trial.amap.world_paths(trial.pose)
    towards = (ends - starts)[:, 0] > 0
    for _ in range(5):
        planned = trial.plan()
        assert planned.end[0] - planned.start[0] <= 0
        assert np.isinf(trial.last_costs[towards]).all()
        assert np.isfinite(trial.last_costs[~towards]).all()
    assert free.end[0] - free.start[0] > 0  # unblocked, it pushed towards the target
    table.blocked = lambda starts, ends, turns=None: np.ones(len(starts), bool)
    with pytest.raises(PathBlockedError, match="every push of the map would hit another object"):
        trial.plan()
    table.close()
