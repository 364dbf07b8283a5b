"""The lookahead on the simulated rig (issue 30): another object, seen by perception, stands on
the straight way to the target; every push goes through the safety layer and the object is
pushed round it, measured on the simulator's true poses."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from shapely.geometry import Polygon
from support import write_sim_config

from pushbot.errors import UnreachableTargetError
from pushbot.model.loader import load_predictor
from pushbot.planning.planner import PlannerConfig
from pushbot.planning.rig_table import RigTable
from pushbot.planning.trial import Trial, collect_priors
from pushbot.rig.build import build_rig
from sim_backend.geometry import transform_points
from sim_backend.shapes import get_shape

#: Wider than configs/sim.yaml's, as the demo's: room to go round.
WORKSPACE = ([0.12, -0.30, 0.0], [0.60, 0.30, 0.30])
PARKED = [0.85, 0.4, 0.0]  # the other object, out of the workspace (unseen) during the priors


@pytest.fixture
def rig(tmp_path):
    others = [{"shape": "circle_7", "pose": PARKED, "height": 0.02}]
    config = write_sim_config(tmp_path / "obstacle.yaml", others=others, pose=[0.36, -0.09, 0.0])
    document = yaml.safe_load(config.read_text())
    document["safety"]["workspace_min"], document["safety"]["workspace_max"] = WORKSPACE
    config.write_text(yaml.safe_dump(document, sort_keys=False))
    rig = build_rig(config)
    with rig:
        yield rig


@pytest.mark.slow
def test_the_rig_pushes_round_another_object_it_perceives(rig):
    table = RigTable(rig)
    rng = np.random.default_rng(4)
    predictor = load_predictor("physics")
    priors = collect_priors(table, rng)
    start = priors["view"].pose
    target = start[:2] + np.array([0.0, 0.22])
    middle = (start[:2] + target) / 2
    other = rig.scene.others[0]
    with rig.scene.lock:
        other.set_pose(np.array([middle[0], middle[1], 0.0]))
    priors["view"] = table.observe()  # the look that sees it
    (seen,) = table.others
    assert seen.pose[:2] == pytest.approx(middle, abs=0.006)
    with pytest.raises(UnreachableTargetError, match="on another object"):
        Trial(table, predictor, priors, middle, rng, "auto")
    trial = Trial(table, predictor, priors, target, rng, "auto", PlannerConfig(max_steps=20))
    assert trial.kind == "lookahead"
    circle = Polygon(transform_points(get_shape("circle_7").vertices, other.pose()))
    pushed = get_shape("rect_10x8").vertices
    closest = np.inf
    while not trial.done:
        trial.execute(trial.plan())
        body = Polygon(transform_points(pushed, rig.scene.object_pose()))
        closest = min(closest, body.distance(circle))
    truth = rig.scene.object_pose()  # rect_10x8: its reference point is its centroid
    assert trial.success
    assert np.linalg.norm(truth[:2] - target) < 0.03 + 0.003  # + perception's error
    assert closest > 0.0
    assert rig.scene.other_poses()[0][:2] == pytest.approx(middle, abs=1e-3)  # never touched
