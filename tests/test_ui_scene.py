"""The UI's scene and status for a trial whose model identified the object's mechanics (a real
viser server; the browser test covers the page itself)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support import free_port

from pushbot.model.loader import load_predictor
from pushbot.planning.sim_table import SimTable
from pushbot.planning.trial import Trial, collect_priors
from pushbot.rig.build import load_rig_config
from pushbot.sessions.display import mechanics_text
from pushbot.ui.scene import Scene
from pushbot.ui.server import make_server, stop_server
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

ROOT = Path(__file__).resolve().parents[1]


def test_the_scene_marks_the_identified_pressure_centre_on_the_object():
    shape = get_shape("rect_10x8")
    props = draw_configurations(shape.vertices, shape.name, 0)[1]
    table = SimTable(shape.vertices, props, np.array([0.0, 0.0, 0.4]))
    rng = np.random.default_rng(0)
    trial = Trial(table, load_predictor("physics"), collect_priors(table, rng),
                  np.array([0.2, 0.1]), rng)  # fmt: skip
    server = make_server("127.0.0.1", free_port())
    try:
        scene = Scene(server, load_rig_config(ROOT / "configs" / "sim.yaml").safety)
        assert not scene.pressure_centre.visible  # nothing identified yet
        planned = trial.plan()
        scene.show_plan(trial, planned)
        found = trial.mechanics()
        assert scene.pressure_centre.visible
        assert np.allclose(scene.pressure_centre.position[:2], found["pressure_centre_m"])
        text = mechanics_text(found)
        assert text.startswith("μ_c ") and " ± " in text and "mm" in text
        trial.execute(planned)  # the marker follows the object
        scene.show_plan(trial, trial.plan())
        moved = trial.mechanics()["pressure_centre_m"]
        assert np.allclose(scene.pressure_centre.position[:2], moved)
    finally:
        stop_server(server)
        table.close()


def test_the_scene_shows_each_push_predicted_against_measured_and_the_running_error():
    from pushbot.sessions.display import PredictionTally

    server = make_server("127.0.0.1", free_port())
    try:
        scene = Scene(server, load_rig_config(ROOT / "configs" / "sim.yaml").safety)
        tally = PredictionTally()
        prior = {"kind": "prior", "before_pose": [0.4, 0.0, 0.0], "after_pose": [0.42, 0.0, 0.1]}
        planned = {"kind": "plan", "before_pose": [0.42, 0.0, 0.1],
                   "after_pose": [0.44, 0.01, 0.2], "predicted": [0.02, 0.013, 0.1 + 0.05]}
        for record in (prior, planned):
            scene.add_push(record)
            tally.add(record)
        assert scene.executed.points.shape == (2, 2, 3)  # both pushes measured
        (arrow,) = scene.predicted.points  # one predicted: the planned push's
        assert np.allclose(arrow[1, :2], [0.44, 0.013])
        assert tally.translation == [pytest.approx(0.003)]
        assert tally.text() == ("prediction error: last 3.0 mm / 2.9° · mean 3.0 mm / 2.9° "
                                "over 1 push")  # fmt: skip
    finally:
        stop_server(server)
