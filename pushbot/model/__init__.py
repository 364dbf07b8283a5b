"""The few-shot model (paper §4.1-4.2): the representation, SimPush tuples, the networks, the
model registry, training, checkpoints, and the affordance predictor the planner calls.

The rule (checked by `tests/test_layers.py`): `sim_backend`'s pybullet-free modules only, never
the simulator itself; of perception only the mask's outline; nothing of `pushbot` above it.
Importing this package does not import torch (the CLI's parser reads `catalogue` only).

May import: pushbot_base, hardware, calibration.outline, sim_backend.errors, sim_backend.geometry,
sim_backend.planar, sim_backend.properties, sim_backend.quasistatic,
sim_backend.quasistatic_batch, sim_backend.shards, pushbot.errors.
"""
