"""Pose targets and other objects in the way (issue 30): the lookahead's search on hand-made
maps, its distance fields against shapely, and whole trials in the pybullet stand-in whose
outcome is read from the simulator's true pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from pushbot.errors import UnreachableTargetError
from pushbot.model.loader import load_predictor
from pushbot.planning.clearance import ClearanceMap
from pushbot.planning.detour import DetourMap
from pushbot.planning.lookahead import Lookahead, LookaheadConfig
from pushbot.planning.planner import AffordanceMap, PlannerConfig
from pushbot.planning.sim_table import SimTable
from pushbot.planning.trial import Trial, collect_priors, refuse_unreachable
from pushbot.sessions.targets import parse_target
from sim_backend.errors import ObstacleContactError
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])


def ring_map(outcomes: list[list[float]]) -> AffordanceMap:
    """A map whose actions sit on a 4 cm circle, one per outcome (dx, dy, dθ), all certain."""
    n = len(outcomes)
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False)
    contacts = 0.04 * np.c_[np.cos(angles), np.sin(angles)]
    normals = -contacts / 0.04
    mean = np.array(outcomes, float)
    std = np.tile([0.001, 0.001, 0.005], (n, 1))
    return AffordanceMap(contacts, normals, np.zeros(n), mean, std, np.arange(n),
                         np.zeros((n, 2)), np.zeros((n, 2)))  # fmt: skip


def test_the_search_composes_pushes_in_the_object_frame_and_turns_for_a_pose():
    """A map with a pure push along the object's x and a pure turn: to reach a point 4 cm ahead
    turned by 40°, the best sequence is two pushes and two turns, and its predicted poses are
    the pushes composed in the object's frame as it turns."""
    amap = ring_map([[0.02, 0.0, 0.0], [0.0, 0.0, math.radians(20)], [-0.02, 0.0, 0.0]])
    search = Lookahead(amap, LookaheadConfig(horizon=4, beam=8, uncertainty_weight=0.0))
    sequence, first_scores = search.plan(np.zeros(3), np.array([0.04, 0.0, math.radians(40)]))
    assert sorted(sequence.indices) == [0, 0, 1, 1]
    assert sequence.poses[-1] == pytest.approx([0.04, 0.0, math.radians(40)], abs=1e-9)
    assert np.isfinite(first_scores[:2]).all() and first_scores[2] > first_scores[0]
    # the same push after a 90° turn moves the object along the table's y
    turned = Lookahead(amap).plan(np.array([0.0, 0.0, math.pi / 2]), np.array([0.0, 0.04]))[0]
    assert turned.indices[0] == 0 and turned.poses[0][:2] == pytest.approx([0.0, 0.02], abs=1e-9)


def test_a_position_target_ignores_the_heading_and_uncertain_pushes_cost_more():
    amap = ring_map([[0.02, 0.0, 0.3], [0.02, 0.0, 0.0]])
    amap.std[0] = [0.02, 0.02, 0.05]  # the same motion, far less certain
    search = Lookahead(amap, LookaheadConfig(horizon=2))
    sequence, scores = search.plan(np.zeros(3), np.array([0.04, 0.0]))
    assert sequence.indices == [1, 1]
    assert scores[0] > scores[1]


def test_no_planned_pose_leaves_the_workspace_or_comes_near_another_object():
    amap = ring_map([[0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, -0.02, 0.0], [-0.02, 0.0, 0.0]])
    wall = np.array([[0.05, -0.3], [0.07, -0.3], [0.07, 0.005], [0.05, 0.005]])  # ends at y=5 mm
    config = LookaheadConfig(horizon=4, beam=32, clearance_m=0.01, clearance_stds=0.0)
    search = Lookahead(amap, config, ClearanceMap([wall]), ((-0.1, -0.02), (0.3, 0.2)),
                       DetourMap(np.array([0.12, 0.0]), np.zeros(2), [wall], 0.05))  # fmt: skip
    sequence, _ = search.plan(np.zeros(3), np.array([0.12, 0.0]))
    body = Polygon(wall)
    for pose in sequence.poses:
        outline = pose[:2] + amap.contacts
        assert np.all(outline >= [-0.1, -0.02]) and np.all(outline <= [0.3, 0.2])
        assert min(body.distance(Point(p)) for p in outline) >= 0.01 - 0.003  # a cell's error
    assert sequence.poses[0][1] > 0  # it goes round the wall's open end, not into it


def test_the_clearance_field_agrees_with_shapely():
    rng = np.random.default_rng(0)
    shape = Polygon(SQUARE).union(Polygon(SQUARE * [0.3, 2.0] + [0.06, 0.0]))  # an L of sorts
    field = ClearanceMap([np.asarray(shape.exterior.coords)])
    points = rng.uniform(-0.2, 0.2, (400, 2))
    exact = np.array([shape.exterior.distance(Point(p)) * (-1 if shape.contains(Point(p)) else 1)
                      for p in points])  # fmt: skip
    outside = (exact > 0) & (exact < 0.2)
    assert np.abs(field(points)[outside] - exact[outside]).max() < 0.003  # about a cell
    assert (field(points)[exact < 0] < 0).all()  # inside reads negative (by up to a cell)
    assert (field(np.array([[5.0, 5.0]])) >= 0.2).all()  # far from everything


def test_the_way_round_is_the_straight_line_where_it_is_clear_and_longer_behind_an_object():
    detour = DetourMap(np.array([0.2, 0.0]), np.array([-0.2, 0.0]), [SQUARE], 0.03)
    clear = np.array([[0.2, 0.1], [0.0, 0.2], [0.15, -0.05]])
    assert detour(clear) == pytest.approx(np.linalg.norm(clear - [0.2, 0.0], axis=1), abs=1e-9)
    behind = detour(np.array([[-0.2, 0.0]]))[0]
    # round the square grown by 3 cm (8 cm half-side): from (-0.2, 0) via its corners
    corner = np.hypot(0.12, 0.08)
    assert behind == pytest.approx(2 * corner + 0.16, rel=0.05)


def test_targets_the_object_cannot_reach_are_refused_in_one_line():
    ring = SQUARE * 0.5  # a 5 cm square about its centroid
    box = ((0.0, 0.0), (0.5, 0.5))
    refuse_unreachable(np.array([0.25, 0.25, 1.0]), ring, box, [])
    with pytest.raises(UnreachableTargetError, match="does not fit inside the workspace"):
        refuse_unreachable(np.array([0.01, 0.25]), ring, box, [])
    other = SQUARE + [0.25, 0.25]
    with pytest.raises(UnreachableTargetError, match="is on another object"):
        refuse_unreachable(np.array([0.26, 0.25]), ring, box, [other])
    with pytest.raises(UnreachableTargetError, match="would lie on another object") as caught:
        refuse_unreachable(np.array([0.32, 0.25, 0.0]), ring, box, [other])
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(("spec", "match"), [
    ("0.3,0.1,abc", "heading must be a number of degrees, got 'abc'"),
    ("0.3,0.1,nan", "heading must be finite"),
    ("0.3,0.1,2,4", "X,Y in metres or X,Y,DEG"),
    ("0.9,0.1,30", "outside the workspace"),
])  # fmt: skip
def test_a_pose_target_spec_is_parsed_or_refused(spec, match):
    from hardware.errors import InvalidInputError

    assert parse_target("0.3,0.1,90", (0, -1), (1, 1)) == pytest.approx([0.3, 0.1, math.pi / 2])
    with pytest.raises(InvalidInputError, match=match):
        parse_target(spec, (0.0, -0.5), (0.6, 0.5))


def _sim_trial(name: str, config: int, yaw: float, seed: int) -> tuple[SimTable, dict, object]:
    shape = get_shape(name)
    props = draw_configurations(shape.vertices, shape.name, 0)[config]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, yaw]),
                     workspace=((-0.5, -0.5), (0.5, 0.5)))  # fmt: skip
    rng = np.random.default_rng(seed)
    return table, collect_priors(table, rng), rng


def test_a_pose_target_is_reached_in_position_and_heading():
    """The object ends within 3 cm and 10° of a pose 30 cm away turned by 120°, measured on the
    simulator's true pose; the greedy planner, given the same target, leaves the heading."""
    table, priors, rng = _sim_trial("l_shape_18x8", 1, 0.4, 5)
    start = priors["view"].pose
    target = np.r_[start[:2] + [0.3 * math.cos(2.5), 0.3 * math.sin(2.5)], start[2] + 2.1]
    config = PlannerConfig(max_steps=20)
    trial = Trial(table, load_predictor("physics"), priors, target, rng, "auto", config)
    assert trial.kind == "lookahead"  # a pose target
    while not trial.done:
        trial.execute(trial.plan())
        assert trial.sequence is not None and 1 <= len(trial.sequence.indices) <= 3
    truth = table.observe().pose  # the exact mask's centroid and the true yaw
    table.close()
    assert trial.success and trial.steps <= 20
    assert np.linalg.norm(truth[:2] - target[:2]) < 0.03
    assert abs(math.remainder(truth[2] - target[2], 2 * math.pi)) < math.radians(10)
    assert trial.result().final_heading_error_rad < math.radians(10)


def test_a_push_that_touches_another_object_fails_the_trial():
    """The simulated table checks the object's path during the push against the other objects:
    a push into one raises and the trial counts it as a failure."""
    table, priors, rng = _sim_trial("rect_10x8", 0, 0.0, 1)
    trial = Trial(table, load_predictor("physics"), priors, priors["view"].pose[:2] + [0.3, 0],
                  rng, "proposed")  # fmt: skip
    body = Polygon(table.vertices).buffer(0)
    pose = table.world.pose()
    ahead = Polygon(SQUARE * 0.3) .buffer(0)
    centre = np.array(pose[:2]) + [0.05 + 0.015 + 0.012, 0.0]  # 1.2 cm past the +x face
    table.set_others([np.asarray(ahead.exterior.coords)[:-1] + centre])
    assert body.is_valid
    # straight into it, from the -x face
    with pytest.raises(ObstacleContactError, match="touched another object"):
        table.push(np.array(pose[:2]) + [-0.05, 0.0], np.array([1.0, 0.0]), 0.0, 0.03)
    trial.collided = True
    assert not trial.success and trial.done
    table.close()


def test_the_lookahead_goes_round_an_object_on_the_straight_path():
    """Another object half-way to the target: the object is pushed round it to within 3 cm,
    never touching it (the simulated path of every push is checked), where the straight-line
    distance alone would hold it in front."""
    table, priors, rng = _sim_trial("t_shape_12x10", 0, -0.5, 3)
    start = priors["view"].pose
    target = start[:2] + [0.3, 0.0]
    obstacle = SQUARE * [0.4, 0.8] + [start[0] + 0.15, start[1]]  # 4 x 8 cm, across the way
    table.set_others([obstacle])
    trial = Trial(table, load_predictor("physics"), priors, target, rng, "auto",
                  PlannerConfig(max_steps=20))  # fmt: skip
    assert trial.kind == "lookahead"  # another object on the table
    straight = LineString([start[:2], target]).intersects(Polygon(obstacle))
    while not trial.done:
        trial.execute(trial.plan())
    truth = table.observe().pose
    table.close()
    assert straight and trial.success and not trial.collided
    assert np.linalg.norm(truth[:2] - target) < 0.03
    assert table.min_clearance_m > 0.0


def test_a_trial_target_that_is_no_pose_or_that_the_object_cannot_reach_is_refused(
    prior_session, tmp_path, capsys
):
    """One line, exit code 2, no trial directory left: a heading that is not a number (before
    anything connects), and a target inside the workspace where the object itself would not
    fit (after the first look, before any push)."""
    from pushbot.cli import main

    for spec, message in (("0.40,0.05,north", "heading must be a number of degrees"),
                          ("0.595,0.0", "does not fit inside the workspace")):  # fmt: skip
        out = tmp_path / "trial"
        code = main(["trial", "--config", "configs/sim.yaml", "--priors", str(prior_session),
                     "--out", str(out), "--target", spec])  # fmt: skip
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and len(err.splitlines()) == 1, err
        assert not out.exists()


@pytest.mark.slow
def test_a_trial_to_a_pose_on_the_simulated_rig_reports_its_heading(prior_session, tmp_path):
    import json

    from pushbot.cli import main
    from pushbot.sessions.log import SessionLog

    log = SessionLog(prior_session, {"kind": "priors"}, resume=True)
    done, _ = log.pushes("prior")
    pose = np.asarray(done[-1]["after_pose"], dtype=float)
    heading = math.degrees(pose[2]) + 60.0
    target = f"{pose[0] + 0.08:.3f},{pose[1] + 0.04:.3f},{heading:.1f}"
    report_file = tmp_path / "trial.json"
    assert main(["trial", "--config", "configs/sim.yaml", "--priors", str(prior_session),
                 "--out", str(tmp_path / "trial"), "--target", target,
                 "--json", str(report_file)]) == 0  # fmt: skip
    report = json.loads(report_file.read_text())
    assert report["planner"] == "lookahead" and report["target_heading_deg"] == pytest.approx(
        heading, abs=0.1)
    assert report["success"] and report["pushes"] <= 20
    assert report["final_error_m"] < 0.03 and report["final_heading_error_deg"] < 10.0
    assert report["heading_threshold_deg"] == 10.0 and report["threshold_m"] == 0.03


def test_evaluate_planning_scores_pose_targets_and_their_headings(tmp_path):
    import json

    from pushbot.cli import main

    out = tmp_path / "pose.json"
    assert main(["evaluate", "planning", "--task", "pose", "--objects", "rect_10x8",
                 "--configs", "1", "--targets", "1", "--model", "physics",
                 "--json", str(out)]) == 0  # fmt: skip
    report = json.loads(out.read_text())
    assert report["protocol"]["task"] == "pose" and report["protocol"]["max_steps"] == 20
    assert report["protocol"]["heading_threshold_deg"] == 10.0
    assert set(report["planners"]) == {"lookahead", "proposed"}
    (row,) = report["rows"]
    for entry in row["results"].values():
        assert entry["final_heading_error_deg"] is not None
        assert entry["success"] == (entry["final_distance_m"] < 0.03
                                    and entry["final_heading_error_deg"] < 10.0)  # fmt: skip


def test_bench_planner_times_the_lookahead_in_each_case(capsys):
    import json

    from pushbot.cli import main

    assert main(["bench", "planner", "--repeats", "40", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["lookahead"]) == {"pose", "obstacle", "pose_and_obstacle"}
    for timing in result["lookahead"].values():
        assert 0 < timing["median_ms"] <= timing["p95_ms"] and timing["first_ms"] > 0
        assert 1 <= timing["sequence_length"] <= 3
    assert result["lookahead_target_ms"] == 100.0


def test_an_object_too_big_for_an_obstacle_before_its_target_is_left_out_and_counted(tmp_path):
    """rect_20x17 reaches 13 cm from its centroid: 30 cm from its target no other object fits
    between; the trial is reported as such, not scored as an obstacle trial."""
    import json

    from pushbot.cli import main

    out = tmp_path / "obstacles.json"
    assert main(["evaluate", "planning", "--task", "obstacles", "--objects", "rect_20x17",
                 "--configs", "1", "--targets", "1", "--planners", "lookahead",
                 "--model", "physics", "--json", str(out)]) == 0  # fmt: skip
    report = json.loads(out.read_text())
    assert report["protocol"]["trials_without_room_for_an_obstacle"] == 1
    assert report["planners"]["lookahead"]["trials"] == 0
    (row,) = report["rows"]
    assert row["no_room"] and row["obstacle"] is None
