"""Choose the physics model's std constants (pushbot.model.physics.CALIBRATION) on the TRAIN split.

Reads the cached fits of `pushbot dataset physics` (train shapes only; the test shapes that
Table 3 scores are never read), and grid-searches the residual / relative / floor constants so
that the test pushes' errors fall within 1σ in 60-76% and within 2σ in 90-98% of cases (they are
heavier-tailed than a Gaussian: 68.3% and 95.4% cannot both be had). Prints the constants to
paste, and the coverage they give.

    python scripts/calibrate_physics_std.py data/simpush_train
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np

from pushbot.model.physics_features import cached_tuples
from pushbot.model.representation import RepresentationConfig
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
    # x and y share constants (the crop's axes are arbitrary); θ has its own
    parts = {"translation": (np.r_[err[:, 0], err[:, 1]], np.r_[mean[:, 0], mean[:, 1]],
                             np.r_[rms[:, 0], rms[:, 1]], (0.0003, 0.0006, 0.001, 0.0015, 0.002)),
             "rotation": (err[:, 2], mean[:, 2], rms[:, 2],
                          tuple(math.radians(d) for d in (0.3, 0.6, 1.0, 1.5, 2.0)))}  # fmt: skip
    chosen = {}
    for name, (e, m, r, floors) in parts.items():
        best = None
        for a, b, g in itertools.product((0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0),
                                         (0.0, 0.05, 0.1, 0.15, 0.2, 0.3), floors):  # fmt: skip
            z = np.abs(e) / np.sqrt((a * r) ** 2 + (b * m) ** 2 + g**2)
            w1, w2 = float(np.mean(z <= 1)), float(np.mean(z <= 2))
            # inside the targets' bands (1σ 60-76%, 2σ 90-98%) first, then near a Gaussian's
            outside = max(0.60 - w1, w1 - 0.76, 0) + max(0.90 - w2, w2 - 0.98, 0)
            loss = 10 * outside + (w1 - 0.683) ** 2 + (w2 - 0.954) ** 2
            if best is None or loss < best[0]:
                best = (loss, a, b, g, w1, w2)
        _, a, b, g, w1, w2 = best
        chosen[name] = (a, b, g)
        print(f"{name}: residual {a}, relative {b}, floor {g:.5f}: within 1σ {w1:.3f}, 2σ {w2:.3f}")
    t, r = chosen["translation"], chosen["rotation"]
    print(f"StdCalibration(residual={(t[0], t[0], r[0])}, relative={(t[1], t[1], r[1])}, "
          f"floor={(t[2], t[2], round(r[2], 6))})")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "data/simpush_train"))
