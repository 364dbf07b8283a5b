"""`pushbot bench train`: tuples per second of the training pipeline, split into its parts.

Times, in this process, the tuple stream (shards read, tuples cut, masks cropped, batches
collated) and one optimiser step of the model (forward, loss, backward, Adagrad) on a batch of
the paper's size, so a profile says which of the two bounds training.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import torch

from pushbot.model.checkpoint import build_model
from pushbot.model.physics_features import physics_tuples
from pushbot.model.registry import TRAINABLE
from pushbot.model.representation import RepresentationConfig
from pushbot.model.training import batches, compute_loss, fit_normalisation, to_torch
from pushbot.model.tuples import PRIORS, collate, select_shards, stream_tuples


def run_bench(
    data: Path, model: str = "anp", steps: int = 10, shards: int = 8, seed: int = 0
) -> dict[str, Any]:
    """Stream and step throughput (tuples/s) of ``model`` on ``shards`` shards of ``data``."""
    chosen = select_shards(Path(data), "all")[:shards]
    rep = RepresentationConfig()
    net = build_model(model, rep, "small")
    size = TRAINABLE[model].batch_size
    make = physics_tuples if net.needs_physics else None
    stream = batches(stream_tuples(chosen, rep, seed, make=make), size)
    t0 = time.perf_counter()
    made = [collate(next(stream)) for _ in range(steps)]
    stream_s = time.perf_counter() - t0
    norm = fit_normalisation(chosen)
    optimiser = torch.optim.Adagrad(net.parameters(), lr=1e-3)
    device = torch.device("cpu")

    def step(arrays: dict) -> None:
        loss = compute_loss(net, model, to_torch(arrays, norm, device), PRIORS, rep.half_extent)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()

    step(made[0])  # warm-up
    t0 = time.perf_counter()
    for arrays in made:
        step(arrays)
    step_s = time.perf_counter() - t0
    tuples = steps * size
    return {
        "model": model,
        "batch_size": size,
        "steps": steps,
        "stream_tuples_per_s": round(tuples / stream_s, 1),
        "step_tuples_per_s": round(tuples / step_s, 1),
        "tuples_per_s": round(tuples / (stream_s + step_s), 1),
        "bound_by": "network step" if step_s > stream_s else "tuple stream",
        "torch_threads": torch.get_num_threads(),
    }
