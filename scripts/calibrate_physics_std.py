"""Choose the physics model's std constants (pushbot.model.physics.CALIBRATION) on the TRAIN split.

Reads the cached fits of `pushbot dataset physics` (train shapes only; the test shapes that
Table 3 scores are never read), and grid-searches the residual / relative / floor constants so
that the test pushes' errors fall within 1σ in 60-76% and within 2σ in 90-98% of cases (they are
heavier-tailed than a Gaussian: 68.3% and 95.4% cannot both be had). Prints the constants to
paste, and the coverage they give.

    python scripts/calibrate_physics_std.py data/simpush_train
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pushbot.model.physics_features import cached_tuples
from pushbot.model.representation import RepresentationConfig
from pushbot.model.std_calibration import choose, coverage
from pushbot.model.tuples import PRIORS, read_shard, select_shards, shard_seed


def collect(directory: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(error, |mean|, rms) per test push and component, from the cached train fits."""
    errors, means, rms = [], [], []
    for shape, config, path in select_shards(directory, "train"):
        rng = np.random.default_rng(shard_seed(0, shape, config))
        for t in cached_tuples(directory, shape, config, read_shard(path), 1000, rng,
                               RepresentationConfig(), rotate=False):  # fmt: skip
            errors.append(t.physics[PRIORS:] - t.outcomes[PRIORS:])
            means.append(np.abs(t.physics[PRIORS:]))
            rms.append(np.broadcast_to(t.physics_rms, t.physics[PRIORS:].shape))
    return np.concatenate(errors), np.concatenate(means), np.concatenate(rms)


def main(directory: Path) -> None:
    err, mean, rms = collect(directory)
    print(f"{len(err)} test pushes from the train split's cached fits")
    chosen = choose(err, mean, rms)  # the grid search `calibrate model-std` uses too
    w1, w2 = coverage(chosen, err, mean, rms)
    print(f"{chosen}: within 1σ {w1:.3f}, 2σ {w2:.3f}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "data/simpush_train"))
