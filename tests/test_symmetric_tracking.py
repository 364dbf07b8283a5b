"""A session on the simulated rig with a 4-fold symmetric object (a cross) whose pushes turn it
by more than 45°: the tracked θ follows the simulator's, push by push (the §5.4 run had lost 90°
of it once the mask alone chose among the cross's symmetric turns)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from pushbot.cli import main
from pushbot.sessions.reading import read_session
from sim_backend.properties import draw_configurations
from sim_backend.shapes import get_shape

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_a_cross_is_tracked_through_turns_beyond_its_symmetry(tmp_path):
    props = draw_configurations(get_shape("cross_12").vertices, "cross_12", 0)[1]
    config = yaml.safe_load((ROOT / "configs" / "sim.yaml").read_text())
    config["scene"].update({
        "shape": "cross_12", "mass": props.mass, "surface_friction": props.surface_friction,
        "contact_friction": props.contact_friction, "com": [props.com_x, props.com_y],
        "inertia_ratio": props.inertia_ratio,
    })  # fmt: skip
    path = tmp_path / "cross.yaml"
    path.write_text(yaml.safe_dump(config))
    out = tmp_path / "session"
    assert main(["collect-priors", "--config", str(path), "--out", str(out), "--pushes", "19",
                 "--seed", "1"]) == 0  # fmt: skip
    errors = []
    for push in read_session(out).pushes:
        measured = push.after[2] - push.before[2]
        true = push.true_after[2] - push.true_before[2]
        errors.append(abs(math.degrees((measured - true + math.pi) % (2 * math.pi) - math.pi)))
    assert len(errors) == 19
    assert max(errors) < 3.0, errors  # push 18 turns it by about 70° as the mask sees it
