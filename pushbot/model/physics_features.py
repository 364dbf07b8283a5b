"""The physics model's predictions as inputs for `hybrid`: per tuple, and cached per shard.

Fitting the physics model costs ~0.1 s a tuple, far more than a training step spends on it, so
training reads fits made once: `pushbot dataset physics` draws ``tuples`` sets of 30 pushes per
shard, fits each set's 12 priors and stores, in ``DIR/physics/<shape>/<config>.npz``, the picks,
the prediction of all 30 pushes (crop frame at angle 0) and the priors' RMS residual. Training
then shows those tuples at fresh random angles every epoch; the fit is rotation-equivariant, so
the stored prediction turns with the tuple.
"""

from __future__ import annotations

import io
import multiprocessing as mp
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pushbot.model.physics import fit_mechanics, predict_mechanics
from pushbot.model.representation import RepresentationConfig, rotate_vectors
from pushbot.model.tuples import (
    PRIORS,
    PUSHES_PER_TUPLE,
    PushTuple,
    read_shard,
    select_shards,
    shard_seed,
    shard_tuples,
)
from pushbot_base.files import atomic_write_bytes
from sim_backend.errors import DatasetError

#: Bumped whenever the physics model's predictions change: older caches are refused.
CACHE_VERSION = 1
CACHE_FOLDER = "physics"


def physics_features(t: PushTuple, priors: int = PRIORS) -> tuple[np.ndarray, np.ndarray, Any]:
    """The fitted model's prediction of every push of ``t``, the priors' RMS residual, the fit."""
    fit = fit_mechanics(t.outline, t.starts[:priors], t.ends[:priors], t.outcomes[:priors])
    mean, _ = predict_mechanics(fit, t.starts, t.ends)
    return mean, fit.residual_rms, fit


def attach_physics(tuples: Iterable[PushTuple], priors: int = PRIORS) -> list[Any]:
    """Fit every tuple and set its ``physics`` and ``physics_rms``; returns the fits."""
    fits = []
    for t in tuples:
        t.physics, t.physics_rms, fit = physics_features(t, priors)
        t.physics_params = np.array([*fit.cop, fit.mu_contact, fit.c])
        fits.append(fit)
    return fits


def cache_path(directory: Path, shape: str, config: int) -> Path:
    return Path(directory) / CACHE_FOLDER / shape / f"{config:03d}.npz"


def _build_one(task: tuple[Path, str, int, Path, int, int]) -> str:
    directory, shape, config, path, tuples, seed = task
    out = cache_path(directory, shape, config)
    if out.exists():
        try:
            with np.load(out) as cache:
                if int(cache["version"]) == CACHE_VERSION:
                    return "kept"
        except (OSError, ValueError, KeyError):
            pass  # unreadable or old: made again
    cols = read_shard(path)
    rng = np.random.default_rng(shard_seed(seed, shape, config))
    picks = np.stack([rng.choice(len(cols["dx"]), PUSHES_PER_TUPLE, replace=False)
                      for _ in range(tuples)])  # fmt: skip
    made = shard_tuples(cols, tuples, rng, RepresentationConfig(), rotate=False, picks=picks)
    fits = attach_physics(made)
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        version=CACHE_VERSION,
        picks=picks,
        physics=np.stack([t.physics for t in made]).astype(np.float32),
        physics_rms=np.stack([t.physics_rms for t in made]).astype(np.float32),
        parameters=np.array([[*f.cop, f.mu_contact, f.c] for f in fits], dtype=np.float32),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, buffer.getvalue())
    return "made"


def build_cache(
    directory: Path,
    split: str = "all",
    tuples: int = 20,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, int]:
    """Fit ``tuples`` tuples of every shard of ``split``; resumable (kept shards are skipped)."""
    from pushbot_base.progress import progress_bar

    tasks = [(Path(directory), shape, config, path, tuples, seed)
             for shape, config, path in select_shards(Path(directory), split)]  # fmt: skip
    counts = {"made": 0, "kept": 0}
    if workers > 1:
        with mp.get_context("fork").Pool(workers) as pool:
            results = pool.imap_unordered(_build_one, tasks)
            for r in progress_bar(results, progress, total=len(tasks), desc="physics fits",
                                  unit="shard"):  # fmt: skip
                counts[r] += 1
    else:
        for task in progress_bar(tasks, progress, desc="physics fits", unit="shard"):
            counts[_build_one(task)] += 1
    return counts


def cached_tuples(
    directory: Path,
    shape: str,
    config: int,
    cols: dict[str, np.ndarray],
    count: int,
    rng: np.random.Generator,
    rep: RepresentationConfig,
    rotate: bool,
) -> list[PushTuple]:
    """Up to ``count`` of the shard's cached tuples, at random angles, physics attached."""
    path = cache_path(directory, shape, config)
    try:
        with np.load(path) as stored:  # read whole, so the file is closed at once
            cache = {key: stored[key] for key in stored.files}
        version = int(cache["version"])
    except (OSError, ValueError, KeyError) as err:
        raise DatasetError(
            f"{path}: no physics fits for this shard ({type(err).__name__}); run "
            f"`pushbot dataset physics --data {directory}`"
        ) from err
    if version != CACHE_VERSION:
        raise DatasetError(f"{path}: physics fits of version {version}, this pushbot makes "
                           f"{CACHE_VERSION}; run `pushbot dataset physics` again")  # fmt: skip
    picks = cache["picks"][:count]
    made = shard_tuples(cols, len(picks), rng, rep, rotate=rotate, picks=picks)
    for t, mean, rms, params in zip(made, cache["physics"], cache["physics_rms"],
                                    cache["parameters"], strict=False):  # fmt: skip
        t.physics = rotate_vectors(mean.astype(np.float64), t.angle)
        t.physics_rms = rms.astype(np.float64)
        t.physics_params = np.r_[rotate_vectors(params[:2].astype(np.float64), t.angle),
                                 params[2:]]  # fmt: skip
    return made


def physics_tuples(
    path: Path,
    shape: str,
    config: int,
    cols: dict[str, np.ndarray],
    count: int,
    rng: np.random.Generator,
    rep: RepresentationConfig,
    rotate: bool,
) -> list[PushTuple]:
    """`cached_tuples` as a `pushbot.model.tuples.TupleMaker`, for the shard at `path`
    (DIR/shards/<shape>/<config>.parquet)."""
    return cached_tuples(path.parents[2], shape, config, cols, count, rng, rep, rotate)
