"""The push planner (paper §4.3) and planning trials: the affordance map and the greedy step
(`planner`), the stepwise trial loop (`trial`), a rig as the trial's table (`rig_table`), and the
evaluation's simulated table (`sim_table`, the only module here that imports pybullet).

May import `hardware`, `calibration`, `sim_backend` and `pushbot.model`.
"""
