"""The model registry on real tuples: shapes, invariances, references, a few training steps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pushbot.model.checkpoint import Normalisation, build_model
from pushbot.model.networks import ResNet50Stem, load_resnet50_weights
from pushbot.model.physics_features import attach_physics
from pushbot.model.registry import REFERENCES, TRAINABLE
from pushbot.model.representation import RepresentationConfig
from pushbot.model.training import compute_loss, to_torch
from pushbot.model.tuples import PRIORS, collate, read_shard, select_shards, shard_tuples

REP = RepresentationConfig(crop_px=32)
NORM = Normalisation(translation_m=0.01, rotation_rad=0.1)


@pytest.fixture(scope="module")
def batch(tiny_dataset: Path) -> dict[str, torch.Tensor]:
    _, _, path = select_shards(tiny_dataset, "train")[0]
    tuples = shard_tuples(read_shard(path), 4, np.random.default_rng(0), REP)
    attach_physics(tuples)  # what `hybrid` is given
    return to_torch(collate(tuples), NORM, torch.device("cpu"))


@pytest.mark.parametrize("name", sorted(TRAINABLE))
def test_every_model_predicts_each_test_push(name: str, batch) -> None:
    torch.manual_seed(0)
    model = build_model(name, REP, "small").eval()
    with torch.no_grad():
        mean, std, _ = model(batch, priors=PRIORS)
    assert mean.shape == (4, 30 - PRIORS, 3)
    assert torch.isfinite(mean).all()
    if model.loss == "nll":
        assert std is not None and (std > 0).all()
    else:
        assert std is None
    if model.needs_physics:  # its mean is the physics prediction plus a learned residual
        without = dict(batch, physics=torch.zeros_like(batch["physics"]))
        with torch.no_grad():
            other, _, _ = model(without, priors=PRIORS)
        assert not torch.allclose(mean, other)


def test_anp_does_not_depend_on_the_order_of_the_priors(batch) -> None:
    torch.manual_seed(0)
    model = build_model("anp", REP, "small").eval()
    perm = torch.randperm(PRIORS)
    shuffled = dict(batch)
    for key in ("starts", "ends", "outcomes"):
        shuffled[key] = torch.cat([batch[key][:, perm], batch[key][:, PRIORS:]], 1)
    with torch.no_grad():
        a, sa, _ = model(batch)
        b, sb, _ = model(shuffled)
    assert torch.allclose(a, b, atol=1e-5) and torch.allclose(sa, sb, atol=1e-5)


def test_anp_uses_the_priors(batch) -> None:
    """Different measured outcomes of the same prior pushes change the prediction."""
    torch.manual_seed(0)
    model = build_model("anp", REP, "small").eval()
    other = dict(batch)
    other["outcomes"] = batch["outcomes"].flip(0)
    with torch.no_grad():
        assert not torch.allclose(model(batch)[0], model(other)[0], atol=1e-4)


def test_knn_returns_the_outcome_of_an_identical_prior(batch) -> None:
    copy = {k: v.clone() for k, v in batch.items()}
    copy["starts"][:, PRIORS] = copy["starts"][:, 3]
    copy["ends"][:, PRIORS] = copy["ends"][:, 3]
    mean, _, _ = REFERENCES["knn"](copy, PRIORS)
    assert torch.equal(mean[:, 0], copy["outcomes"][:, 3])


def test_prior_mean_is_the_mean_of_the_priors(batch) -> None:
    mean, std, _ = REFERENCES["prior_mean"](batch, PRIORS)
    expected = batch["outcomes"][:, :PRIORS].mean(1)
    assert torch.allclose(mean[:, 5], expected) and (std > 0).all()


@pytest.mark.parametrize("name", ["anp", "pushnet"])
def test_a_tiny_model_learns_a_batch(name: str, batch) -> None:
    """A few Adagrad steps on real tuples lower the loss (NLL for anp, MSE + CoM for pushnet)."""
    torch.manual_seed(0)
    model = build_model(name, REP, "small")
    opt = torch.optim.Adagrad(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(25):
        loss = compute_loss(model, name, batch, PRIORS, REP.half_extent)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:3])


def _torchvision_style_state(stem: ResNet50Stem) -> dict[str, torch.Tensor]:
    state = {k: torch.randn_like(v.float()) if v.is_floating_point() else v
             for k, v in stem.state_dict().items()}  # fmt: skip
    state["fc.weight"] = torch.randn(1000, 2048)  # layers pushbot does not use are ignored
    state["layer4.2.conv3.weight"] = torch.randn(2048, 512, 1, 1)
    return state


def test_resnet50_weights_initialise_the_paper_backbone(tmp_path: Path) -> None:
    stem = ResNet50Stem()
    state = _torchvision_style_state(stem)
    torch.save(state, tmp_path / "resnet50.pth")
    assert load_resnet50_weights(stem, tmp_path / "resnet50.pth") == len(stem.state_dict())
    assert torch.equal(stem.conv1.weight, state["conv1.weight"])
    assert torch.equal(stem.layer1[2].bn3.running_var, state["layer1.2.bn3.running_var"])
    stem.train()
    assert not stem.bn1.training, "pretrained batch-norm statistics stay frozen"


def test_a_file_that_is_not_resnet50_is_refused(tmp_path: Path) -> None:
    from pushbot.errors import CheckpointError

    torch.save({"conv1.weight": torch.zeros(64, 3, 7, 7)}, tmp_path / "partial.pth")
    with pytest.raises(CheckpointError, match="not a torchvision ResNet50"):
        load_resnet50_weights(ResNet50Stem(), tmp_path / "partial.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_resnet50_weights(ResNet50Stem(), tmp_path / "junk.pth")


def test_the_torch_free_catalogue_lists_the_registry():
    from pushbot.model.catalogue import ALL_MODEL_NAMES
    from pushbot.model.registry import ALL_MODELS

    assert ALL_MODEL_NAMES == ALL_MODELS
