"""The checkpoint shipped inside the package: loads on CPU, is small, and predicts sensibly."""

from __future__ import annotations

import numpy as np

from pushbot.bench.affordance import simulated_priors
from pushbot.model.affordance import AffordancePredictor, representative_actions
from pushbot.model.checkpoint import load_checkpoint, shipped_checkpoint
from pushbot_base.topdown import METRES_PER_PIXEL


def test_the_shipped_checkpoint_is_small_and_loads_on_cpu() -> None:
    path = shipped_checkpoint()
    assert path.is_file() and path.stat().st_size <= 20 * 1024 * 1024
    loaded = load_checkpoint()
    assert loaded.name == "hybrid" and "optimizer" not in loaded.payload
    paper = load_checkpoint(path.with_name("anp.pt"))  # the paper's model ships beside it
    assert paper.name == "anp" and "optimizer" not in paper.payload
    assert next(loaded.model.parameters()).device.type == "cpu"


def test_the_shipped_model_predicts_a_map_with_uncertainty() -> None:
    """On an unseen test shape, predictions are finite, std positive, and the pushes along the
    inward normal move the object roughly along the push (positive dot product on average)."""
    predictor = AffordancePredictor.from_checkpoint()
    priors = simulated_priors("cross_12", 12, seed=3)
    predictor.set_object(priors["mask"], METRES_PER_PIXEL, priors["starts"], priors["ends"],
                         priors["outcomes"])  # fmt: skip
    actions = representative_actions(priors["vertices"])
    mean, std = predictor.predict(actions.starts, actions.ends)
    assert mean.shape == (500, 3) and np.isfinite(mean).all() and (std > 0).all()
    straight = actions.angles == 0.0
    along = np.sum(mean[straight, :2] * actions.normals[straight], axis=1)
    assert np.mean(along > 0) > 0.9
