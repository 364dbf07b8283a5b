"""Choosing a predictor by name: `physics` (no checkpoint) or the network in a checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hardware.errors import InvalidInputError
from pushbot.errors import CheckpointError
from pushbot.model.predictors import PHYSICS, PhysicsPredictor


def load_predictor(
    model: str | None = None, checkpoint: Path | None = None, model_std: Path | None = None
) -> Any:
    """``physics`` (no checkpoint; the default when neither is given: docs/model.md says why),
    with the std constants of ``model_std`` (`calibrate model-std`) where given, or the network
    in ``checkpoint`` (with a ``model`` name and no checkpoint, the shipped one); a ``model``
    name other than the checkpoint's is refused in one line."""
    if model == PHYSICS or (model is None and checkpoint is None):
        if checkpoint is not None:
            raise InvalidInputError("the physics model takes no checkpoint; drop --checkpoint")
        if model_std is None:
            return PhysicsPredictor()
        from pushbot.model.std_calibration import read

        return PhysicsPredictor(read(model_std))
    if model_std is not None:
        raise InvalidInputError("--model-std is the physics model's; a network has its own std")
    # torch loads only for a network
    from pushbot.model.affordance import AffordancePredictor
    from pushbot.model.catalogue import TRAINABLE_SUMMARIES
    from pushbot.model.checkpoint import checkpoint_label, load_checkpoint

    if model is not None and model not in TRAINABLE_SUMMARIES:
        raise InvalidInputError(f"unknown model {model!r}; one of {PHYSICS}, "
                                f"{', '.join(TRAINABLE_SUMMARIES)}")  # fmt: skip

    loaded = load_checkpoint(checkpoint)
    if model is not None and loaded.name != model:
        raise CheckpointError(
            f"{checkpoint_label(checkpoint)}: holds model {loaded.name!r}, not {model!r}"
        )
    return AffordancePredictor(loaded)
