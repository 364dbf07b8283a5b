"""The push planner (paper §4.3) and planning trials: the affordance map and the greedy step
(`planner`), the search over sequences of pushes for pose targets and other objects in the way
(`lookahead`, with its distance fields `clearance` and `detour`), the stepwise trial loop
(`trial`), a rig as the trial's table (`rig_table`), and the evaluation's simulated table
(`sim_table`, the only module here that imports pybullet).

The rule (checked by `tests/test_layers.py`): the model and the rig below it; `rig_table` and
`trial` never load pybullet (a real rig runs through them).

May import: pushbot_base, hardware, calibration, sim_backend, pushbot.errors, pushbot.model,
pushbot.rig.
"""
