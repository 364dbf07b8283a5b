"""The model registry: the proposed ANP model, the baselines and ablations of §5.2, references.

Every trainable model maps a batch (crop-frame, normalised) to a predicted mean and, where the
model has one, a std of (dx, dy, dθ) for each test push::

    mean, std, aux = model(batch, priors=12)

``batch`` holds ``mask`` (B, R, R), ``starts``/``ends`` (B, N, 2) in metres, ``outcomes``
(B, N, 3) normalised (only the first ``priors`` are read), ``properties`` (B, 8), ``outline``
(B, V, 2) with ``outline_size`` (B,). The first ``priors`` pushes are the priors and the rest
the tests. ``knn``, ``prior_mean`` and ``physics``
(the quasi-static model identified from the priors) need no training and are plain functions of
the same batch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pushbot.model.catalogue import TRAINABLE_SUMMARIES
from pushbot.model.networks import (
    FEATURES,
    AttentionBlock,
    GaussianHead,
    PushEncoder,
    ResidualAttention,
    mlp,
)
from pushbot.model.physics import fit_mechanics, predict_mechanics, prediction_std
from pushbot.model.representation import RepresentationConfig, action_maps, pixel_grid

Batch = dict[str, torch.Tensor]
Prediction = tuple[torch.Tensor, torch.Tensor | None, dict[str, torch.Tensor]]


class PushModel(nn.Module):
    """Base: holds the representation and turns pusher points into images or vectors."""

    #: "nll" (Gaussian negative log-likelihood) or "mse" (the paper's loss for the baselines).
    loss = "nll"
    needs_properties = False
    #: the batch must carry the physics model's predictions (``physics``, ``physics_rms``)
    needs_physics = False

    def __init__(self, representation: RepresentationConfig, backbone: str = "small") -> None:
        super().__init__()
        self.representation = representation
        self.backbone = backbone
        self.register_buffer("grid", pixel_grid(representation), persistent=False)

    def images(self, mask: torch.Tensor, starts: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
        """(B, N, 3, R, R): the mask stacked with each push's two action maps."""
        maps = action_maps(starts, ends, self.grid, self.representation)
        m = mask[:, None, None].expand(-1, starts.shape[1], 1, -1, -1)
        return torch.cat([m, maps], dim=2)

    def action_vectors(self, starts: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
        """(B, N, 4): [x_s, y_s, x_t, y_t] divided by the crop's half side."""
        return torch.cat([starts, ends], -1) / self.representation.half_extent


class ANP(PushModel):
    """The proposed model (Fig. 5): push embedding, 2 self-attentions, cross-attention, cascaded
    residual attention, Gaussian head."""

    def __init__(self, representation: RepresentationConfig, backbone: str = "small") -> None:
        super().__init__(representation, backbone)
        self.build_embedding()
        self.self_attention_1 = AttentionBlock()
        self.self_attention_2 = AttentionBlock()
        self.query = nn.Linear(FEATURES, FEATURES)
        self.cross_attention = AttentionBlock()
        self.build_decoder()
        self.head = GaussianHead()

    # -- push embedding (Fig. 5a); ablations override ------------------------------------------
    def build_embedding(self) -> None:
        self.encoder = PushEncoder(self.representation.crop_px, self.backbone)
        self.outcome_fcn = mlp(3, FEATURES, FEATURES)
        self.combine = ResidualAttention()

    def embed_actions(self, batch: Batch, sl: slice) -> torch.Tensor:
        """f_d for the pushes in ``sl``."""
        return self.encoder(
            self.images(batch["mask"], batch["starts"][:, sl], batch["ends"][:, sl])
        )

    def embed_priors(self, batch: Batch, f_d: torch.Tensor, priors: int) -> torch.Tensor:
        """f_e for the priors from their f_d and outcomes."""
        return self.combine(f_d, self.outcome_fcn(batch["outcomes"][:, :priors]))

    # -- decoder (Fig. 5c, Fig. 6); Model III overrides -----------------------------------------
    def build_decoder(self) -> None:
        self.cascade_1 = ResidualAttention()
        self.cascade_2 = ResidualAttention()

    def decode(self, f_c: torch.Tensor, f_d: torch.Tensor, f_m: torch.Tensor) -> torch.Tensor:
        return self.cascade_2(self.cascade_1(f_d, f_c), f_m.expand_as(f_d))

    def forward(self, batch: Batch, priors: int = 12) -> Prediction:
        n = batch["starts"].shape[1]
        f_d_all = self.embed_actions(batch, slice(0, n))
        f_d_p, f_d_t = f_d_all[:, :priors], f_d_all[:, priors:]
        f_e = self.embed_priors(batch, f_d_p, priors)
        f_s = self.self_attention_1(f_e, f_e, f_e)
        f_m = self.self_attention_2(f_e, f_e, f_e).mean(dim=1, keepdim=True)
        f_c = self.cross_attention(self.query(f_d_t), self.query(f_d_p), f_s)
        mean, std = self.head(self.decode(f_c, f_d_t, f_m))
        return mean, std, {}


class FeatureANP(ANP):
    """Model I: no mask; priors embedded by FCN(7, 128, 256), tests by FCN(4, 128, 256)."""

    def build_embedding(self) -> None:
        self.prior_fcn = mlp(7, 128, FEATURES)
        self.test_fcn = mlp(4, 128, FEATURES)

    def embed_actions(self, batch: Batch, sl: slice) -> torch.Tensor:
        return self.test_fcn(self.action_vectors(batch["starts"][:, sl], batch["ends"][:, sl]))

    def embed_priors(self, batch: Batch, f_d: torch.Tensor, priors: int) -> torch.Tensor:
        actions = self.action_vectors(batch["starts"][:, :priors], batch["ends"][:, :priors])
        return self.prior_fcn(torch.cat([actions, batch["outcomes"][:, :priors]], -1))


class NoActionMapsANP(ANP):
    """Model II: the CNN sees the mask tiled to 3 channels; actions are 4-D vectors."""

    def build_embedding(self) -> None:
        super().build_embedding()
        self.action_fcn = mlp(4, 128, FEATURES)
        self.merge = mlp(2 * FEATURES, FEATURES)

    def embed_actions(self, batch: Batch, sl: slice) -> torch.Tensor:
        shape_feature = self.encoder(batch["mask"][:, None].expand(-1, 3, -1, -1))  # once a tuple
        actions = self.action_fcn(self.action_vectors(batch["starts"][:, sl], batch["ends"][:, sl]))
        return self.merge(torch.cat([shape_feature[:, None].expand_as(actions), actions], -1))


class NoResidualAttentionANP(ANP):
    """Model III: f_m, f_d, f_c concatenated into an MLP instead of the cascaded attention."""

    def build_decoder(self) -> None:
        self.decoder_mlp = mlp(3 * FEATURES, FEATURES, FEATURES)

    def decode(self, f_c: torch.Tensor, f_d: torch.Tensor, f_m: torch.Tensor) -> torch.Tensor:
        return self.decoder_mlp(torch.cat([f_m.expand_as(f_d), f_d, f_c], -1))


class HybridANP(ANP):
    """The ANP given the physics model's prediction of every push (fitted to the priors) and
    the priors' RMS residual; the priors' outcomes enter as residuals from that prediction, and
    the head predicts the test pushes' residual and its std (the physics prediction is added)."""

    needs_physics = True

    def build_embedding(self) -> None:
        super().build_embedding()
        self.physics_fcn = mlp(6, 128, FEATURES)
        self.physics_merge = ResidualAttention()

    def embed_actions(self, batch: Batch, sl: slice) -> torch.Tensor:
        f_d = super().embed_actions(batch, sl)
        physics = batch["physics"][:, sl]
        rms = batch["physics_rms"][:, None].expand_as(physics)
        return self.physics_merge(f_d, self.physics_fcn(torch.cat([physics, rms], -1)))

    def embed_priors(self, batch: Batch, f_d: torch.Tensor, priors: int) -> torch.Tensor:
        residual = batch["outcomes"][:, :priors] - batch["physics"][:, :priors]
        return self.combine(f_d, self.outcome_fcn(residual))

    def forward(self, batch: Batch, priors: int = 12) -> Prediction:
        residual, std, aux = super().forward(batch, priors)
        return batch["physics"][:, priors:] + residual, std, aux


class NaiveCNN(PushModel):
    """Baseline: mask + action maps + the 8 privileged properties -> ΔO, one push at a time."""

    loss = "mse"
    #: The simulator's true properties are an input: unknown for a real object.
    needs_properties = True

    def __init__(self, representation: RepresentationConfig, backbone: str = "small") -> None:
        super().__init__(representation, backbone)
        self.encoder = PushEncoder(representation.crop_px, backbone)
        self.property_fcn = mlp(8, 128, FEATURES)
        self.predictor = mlp(2 * FEATURES, FEATURES, 128, 3, last_activation=False)

    def forward(self, batch: Batch, priors: int = 12) -> Prediction:
        sl = slice(priors, batch["starts"].shape[1])
        f_d = self.encoder(self.images(batch["mask"], batch["starts"][:, sl], batch["ends"][:, sl]))
        f_p = self.property_fcn(batch["properties"])[:, None].expand_as(f_d)
        return self.predictor(torch.cat([f_d, f_p], -1)), None, {}


class PushNetLSTM(PushModel):
    """Adapted Push-Net: the prior pushes (mask, action maps, ΔO) through an LSTM; the state and
    the test push predict ΔO; an auxiliary head predicts the CoM (its loss is added)."""

    loss = "mse"

    def __init__(self, representation: RepresentationConfig, backbone: str = "small") -> None:
        super().__init__(representation, backbone)
        self.encoder = PushEncoder(representation.crop_px, backbone)
        self.outcome_fcn = mlp(3, FEATURES)
        self.lstm = nn.LSTM(2 * FEATURES, FEATURES, batch_first=True)
        self.predictor = mlp(2 * FEATURES, FEATURES, 128, 3, last_activation=False)
        self.com_head = mlp(FEATURES, 128, 2, last_activation=False)

    def forward(self, batch: Batch, priors: int = 12) -> Prediction:
        n = batch["starts"].shape[1]
        f_d = self.encoder(self.images(batch["mask"], batch["starts"], batch["ends"]))
        steps = torch.cat([f_d[:, :priors], self.outcome_fcn(batch["outcomes"][:, :priors])], -1)
        _, (h, _) = self.lstm(steps)
        state = h[-1][:, None].expand(-1, n - priors, -1)
        mean = self.predictor(torch.cat([state, f_d[:, priors:]], -1))
        return mean, None, {"com": self.com_head(h[-1])}


@dataclass(frozen=True)
class ModelSpec:
    """A registered model: how to build it and the paper's batch size for it."""

    build: Callable[[RepresentationConfig, str], PushModel]
    batch_size: int
    summary: str


TRAINABLE: dict[str, ModelSpec] = {
    name: ModelSpec(build, batch, TRAINABLE_SUMMARIES[name])
    for name, build, batch in (
        ("anp", ANP, 32),
        ("hybrid", HybridANP, 32),
        ("naive_cnn", NaiveCNN, 128),
        ("pushnet", PushNetLSTM, 32),
        ("feature", FeatureANP, 32),
        ("no_action_maps", NoActionMapsANP, 32),
        ("no_residual_attention", NoResidualAttentionANP, 32),
    )
}


def knn_predict(batch: Batch, priors: int = 12) -> Prediction:
    """The outcome of the prior whose (start, end) is nearest to each test push."""
    act = torch.cat([batch["starts"], batch["ends"]], -1)
    dist = torch.cdist(act[:, priors:], act[:, :priors])
    nearest = dist.argmin(-1)
    outcomes = batch["outcomes"][:, :priors]
    mean = torch.gather(outcomes, 1, nearest[..., None].expand(-1, -1, 3))
    return mean, None, {}


def prior_mean_predict(batch: Batch, priors: int = 12) -> Prediction:
    """The mean of the prior outcomes for every test push; their std as the uncertainty."""
    outcomes = batch["outcomes"][:, :priors]
    n = batch["starts"].shape[1] - priors
    mean = outcomes.mean(1, keepdim=True).expand(-1, n, -1)
    std = outcomes.std(1, keepdim=True).clamp_min(1e-3).expand(-1, n, -1)
    return mean, std, {}


def physics_predict(batch: Batch, priors: int = 12) -> Prediction:
    """The quasi-static model fitted to each tuple's priors (outcomes in metres, as the
    evaluation gives references); ``aux`` holds the identified parameters per tuple. A batch
    that already carries the fits (``physics``, ``physics_rms``, ``physics_params``) is read."""
    if "physics_params" in batch:
        mean = batch["physics"][:, priors:]
        rms = batch["physics_rms"][:, None].double().numpy()
        std = torch.from_numpy(prediction_std(mean.double().numpy(), rms)).float()
        p = batch["physics_params"]
        return mean, std, {"cop": p[:, :2], "mu_contact": p[:, 2], "limit_surface_c": p[:, 3]}
    outline = batch["outline"].double().numpy()
    sizes = batch["outline_size"].numpy()
    starts, ends = batch["starts"].double().numpy(), batch["ends"].double().numpy()
    outcomes = batch["outcomes"].double().numpy()
    means, stds, params = [], [], []
    for b in range(len(outline)):
        fit = fit_mechanics(outline[b, : sizes[b]], starts[b, :priors], ends[b, :priors],
                            outcomes[b, :priors])  # fmt: skip
        mean, std = predict_mechanics(fit, starts[b, priors:], ends[b, priors:])
        means.append(mean)
        stds.append(std)
        params.append([*fit.cop, fit.mu_contact, fit.c])
    p = torch.tensor(np.array(params), dtype=torch.float32)
    aux = {"cop": p[:, :2], "mu_contact": p[:, 2], "limit_surface_c": p[:, 3]}
    return (torch.tensor(np.array(means), dtype=torch.float32),
            torch.tensor(np.array(stds), dtype=torch.float32), aux)  # fmt: skip


REFERENCES: dict[str, Callable[[Batch, int], Prediction]] = {
    "knn": knn_predict,
    "prior_mean": prior_mean_predict,
    "physics": physics_predict,
}

ALL_MODELS = (*TRAINABLE, *REFERENCES)
