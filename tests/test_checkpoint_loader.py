"""The checkpoint loader's refusals (each the project's error with a message that names what is
wrong, and one line with exit code 2 from the command line, nothing made) and
`export_checkpoint`: a copy without the optimizer's state that predicts the same."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from pushbot.cli import main
from pushbot.errors import CheckpointError
from pushbot.model.affordance import AffordancePredictor, representative_actions
from pushbot.model.checkpoint import (
    export_checkpoint,
    load_checkpoint,
    read_payload,
    shipped_checkpoint,
)
from pushbot_base.topdown import MASK_SIZE, METRES_PER_PIXEL
from sim_backend.geometry import rasterize_polygon

ANP = shipped_checkpoint().with_name("anp.pt")


@pytest.fixture(scope="module")
def payload() -> dict[str, Any]:
    """The shipped `anp` checkpoint's dict, to spoil one part at a time."""
    return read_payload(ANP)


def spoiled(payload: dict[str, Any], path: Path, change) -> Path:
    copy = {**payload, "representation": dict(payload["representation"]),
            "normalisation": dict(payload["normalisation"])}  # fmt: skip
    change(copy)
    torch.save(copy, path)
    return path


def without(key: str):
    return lambda p: p.pop(key)


def setting(section: str, key: str, value: object):
    return lambda p: p[section].__setitem__(key, value)


REFUSALS = [
    *[(without(key), f"checkpoint lacks '{key}'")
      for key in ("model", "backbone", "representation", "normalisation", "state_dict")],
    (lambda p: p.__setitem__("model", "transformer9000"), "unknown model 'transformer9000'"),
    (setting("representation", "crop_px", 4), "bad representation or normalisation (crop_px"),
    (setting("representation", "colour", True), "bad representation or normalisation"),
    (setting("normalisation", "translation_m", 0.0), "normalisation scales must be positive"),
    (setting("normalisation", "rotation_rad", -0.1), "normalisation scales must be positive"),
    (setting("normalisation", "translation_m", math.nan), "normalisation scales must be positive"),
]  # fmt: skip


@pytest.mark.parametrize(("change", "message"), REFUSALS)
def test_a_spoiled_checkpoint_is_refused_saying_what_is_wrong(payload, tmp_path, change, message):
    path = spoiled(payload, tmp_path / "bad.pt", change)
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(path)
    text = str(refused.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text


@pytest.mark.parametrize(("change", "message"), [REFUSALS[0], REFUSALS[5], REFUSALS[8]])
def test_the_command_line_refuses_a_spoiled_checkpoint_in_one_line(
    payload, tmp_path, capsys, change, message
):
    path = spoiled(payload, tmp_path / "bad.pt", change)
    report = tmp_path / "planning.json"
    code = main(["evaluate", "planning", "--objects", "test", "--configs", "1", "--targets", "1",
                 "--planners", "baseline", "--max-steps", "1", "--checkpoint", str(path),
                 "--json", str(report)])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("pushbot: error: ") and "\n" not in err
    assert message in err and "Traceback" not in err
    assert not report.exists()  # refused before any trial


def test_an_exported_checkpoint_drops_the_training_state_and_predicts_the_same(payload, tmp_path):
    training = {**payload, "optimizer": {"state": {}, "param_groups": [{"lr": 1e-3}]},
                "scheduler": {"last_epoch": 3}}  # fmt: skip
    source = tmp_path / "trained.pt"
    torch.save(training, source)
    exported = export_checkpoint(source, tmp_path / "ship" / "anp.pt")
    assert exported == tmp_path / "ship" / "anp.pt"
    written = read_payload(exported)
    assert "optimizer" not in written and "scheduler" not in written
    assert set(written) == set(payload) and written["model"] == "anp"
    assert exported.stat().st_size < source.stat().st_size * 1.01  # nothing else added

    # a 10 x 8 cm box and made-up priors: the same input to both
    box = np.array([[-0.05, -0.04], [0.05, -0.04], [0.05, 0.04], [-0.05, 0.04]])
    mask = rasterize_polygon(box, METRES_PER_PIXEL, MASK_SIZE)
    rng = np.random.default_rng(0)
    priors = representative_actions(box, points=12, angles_deg=(0.0,))
    outcomes = rng.normal(0.0, [0.01, 0.01, 0.1], (12, 3))
    actions = representative_actions(box)
    predictions = []
    for path in (source, exported):
        predictor = AffordancePredictor(load_checkpoint(path))
        predictor.set_object(mask, METRES_PER_PIXEL, priors.starts, priors.ends, outcomes)
        predictions.append(predictor.predict(actions.starts, actions.ends))
    (mean, std), (mean_exported, std_exported) = predictions
    assert np.isfinite(mean).all() and np.abs(mean).max() > 1e-4  # real predictions
    np.testing.assert_array_equal(mean_exported, mean)
    np.testing.assert_array_equal(std_exported, std)


def test_export_refuses_a_file_that_is_no_checkpoint_and_writes_nothing(tmp_path):
    source = tmp_path / "notes.pt"
    source.write_text("not a checkpoint")
    destination = tmp_path / "out" / "model.pt"
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        export_checkpoint(source, destination)
    assert not destination.exists()
