"""The few-shot model (paper §4.1-4.2): the representation, SimPush tuples, the networks, the
model registry, training, checkpoints, and the affordance predictor the planner calls.

May import `hardware` and `sim_backend`'s pybullet-free modules (geometry, planar, properties);
never the simulator itself, nor `pushbot.planning`, `sessions`, `ui` or `cli`. Importing this
package does not import torch (the CLI's parser reads `catalogue` only).
"""
