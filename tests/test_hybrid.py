"""The `hybrid` model: physics fits cached per shard, training on them, planning with it."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pushbot.cli import main
from pushbot.model.checkpoint import load_checkpoint
from pushbot.model.loader import load_predictor
from pushbot.model.physics_features import cache_path, cached_tuples, physics_features
from pushbot.model.representation import RepresentationConfig
from pushbot.model.training import TrainConfig, to_torch, train
from pushbot.model.tuples import PRIORS, collate, read_shard, select_shards, shard_tuples
from sim_backend.errors import DatasetError


@pytest.fixture(scope="module")
def fitted_dataset(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the session's dataset with the physics fits cached (the session's stays as
    generated: other tests must not see the caches)."""
    copy = tmp_path_factory.mktemp("fitted") / "tiny"
    shutil.copytree(tiny_dataset, copy)
    assert main(["dataset", "physics", "--data", str(copy), "--tuples", "4",
                 "--no-progress"]) == 0  # fmt: skip
    return copy


def test_fitting_with_workers_ends_without_a_traceback(tiny_dataset: Path, tmp_path: Path):
    """The pool's workers are ended by SIGTERM; the command's own SIGTERM handler (inherited by
    fork) must not turn that into a traceback per worker."""
    copy = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, copy)
    r = subprocess.run(
        [sys.executable, "-m", "pushbot.cli", "dataset", "physics", "--data", str(copy),
         "--tuples", "2", "--workers", "2", "--no-progress"],
        capture_output=True, text=True, timeout=170,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and "Terminated" not in r.stderr, r.stderr


def test_cached_fits_turn_with_the_tuple(fitted_dataset: Path):
    """A cached tuple at a random angle carries the prediction a fresh fit would make."""
    shape, config, path = select_shards(fitted_dataset, "all")[0]
    assert cache_path(fitted_dataset, shape, config).is_file()
    cols = read_shard(path)
    rep = RepresentationConfig()
    tuples = cached_tuples(fitted_dataset, shape, config, cols, 2, np.random.default_rng(3), rep,
                           rotate=True)  # fmt: skip
    assert len(tuples) == 2 and abs(tuples[0].angle) > 0
    fresh, rms, _ = physics_features(tuples[0])
    # equal within the fit's own tolerance (its starting grid lies in the crop's axes)
    assert np.allclose(fresh[:, :2], tuples[0].physics[:, :2], atol=5e-4)
    assert np.allclose(fresh[:, 2], tuples[0].physics[:, 2], atol=math.radians(0.5))
    assert np.allclose(rms, tuples[0].physics_rms, rtol=0.1, atol=1e-4)


def test_a_dataset_without_fits_is_refused_in_one_line(tiny_dataset: Path, tmp_path: Path):
    shape, config, path = select_shards(tiny_dataset, "all")[0]
    with pytest.raises(DatasetError, match="run `pushbot dataset physics") as err:
        cached_tuples(tmp_path, shape, config, read_shard(path), 2, np.random.default_rng(0),
                      RepresentationConfig(), rotate=False)  # fmt: skip
    assert "\n" not in str(err.value)


def test_hybrid_trains_from_an_anp_and_plans_through_the_predictor(
    fitted_dataset: Path, tiny_checkpoint: Path, tmp_path: Path
):
    out = tmp_path / "hybrid.pt"
    summary = train(TrainConfig(data=fitted_dataset, model="hybrid", out=out, epochs=1,
                                max_steps=2, batch_size=4, tuples_per_config=4, progress=False,
                                init_from=tiny_checkpoint))  # fmt: skip
    assert summary["epochs_done"] == 1
    loaded = load_checkpoint(out)
    anp = load_checkpoint(tiny_checkpoint)
    assert loaded.name == "hybrid" and loaded.normalisation == anp.normalisation
    # the encoder started from the anp's weights (one step of Adagrad moves them by <= lr)
    a = anp.model.state_dict()["encoder.fc.weight"]
    h = loaded.model.state_dict()["encoder.fc.weight"]
    assert torch.max(torch.abs(a - h)) < 3e-3
    # the prediction is the physics model's plus the learned residual
    shape, config, path = select_shards(fitted_dataset, "all")[0]
    tuples = shard_tuples(read_shard(path), 2, np.random.default_rng(1), loaded.representation)
    for t in tuples:
        t.physics, t.physics_rms, _ = physics_features(t)
    batch = to_torch(collate(tuples), loaded.normalisation, torch.device("cpu"))
    physics = batch["physics"][:, PRIORS:]
    head = loaded.model.head
    learned = []  # what the Gaussian head outputs as the mean: the residual
    hook = head.register_forward_hook(lambda _m, _i, out: learned.append(out[0]))
    with torch.inference_mode():
        mean, std, _ = loaded.model(batch, priors=PRIORS)
    hook.remove()
    assert mean.shape == (2, 18, 3) and torch.all(std > 0)
    assert torch.max(torch.abs(learned[0])) > 1e-3  # a residual that is not nothing
    assert torch.allclose(mean, physics + learned[0], atol=1e-6)
    with torch.no_grad():  # no residual: the physics model's prediction itself
        head.net[-1].weight[:3] = 0.0
        head.net[-1].bias[:3] = 0.0
        alone, _, _ = loaded.model(batch, priors=PRIORS)
    assert torch.allclose(alone, physics, atol=1e-6)
    predictor = load_predictor("hybrid", out)
    from pushbot.bench.affordance import simulated_priors

    priors = simulated_priors("rect_10x8", 12, 0)
    from pushbot_base.topdown import METRES_PER_PIXEL

    predictor.set_object(priors["mask"], METRES_PER_PIXEL, priors["starts"], priors["ends"],
                         priors["outcomes"])  # fmt: skip
    m, s = predictor.predict(priors["starts"], priors["ends"])
    assert m.shape == (12, 3) and np.all(s > 0)
    identified = predictor.identified()
    assert identified is not None and identified["mu_contact"] > 0
    assert math.isfinite(identified["limit_surface_c_m"])


def test_init_from_another_family_is_refused(fitted_dataset: Path, tmp_path: Path, capsys):
    bogus = tmp_path / "pushnet.pt"
    train(TrainConfig(data=fitted_dataset, model="feature", out=bogus, epochs=1, max_steps=1,
                      batch_size=4, tuples_per_config=4, progress=False))  # fmt: skip
    code = main(["train", "--data", str(fitted_dataset), "--model", "naive_cnn", "--out",
                 str(tmp_path / "x.pt"), "--init-from", str(bogus), "--epochs", "1",
                 "--max-steps", "1", "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "no weights fit model" in err and len(err.strip().splitlines()) == 1
