"""Recorded sessions on a rig: the append-only session log, the prior-push and trial runners,
their observers, the operator's controls (a worker thread, e-stop) and the rerun recording.

The rule (checked by `tests/test_layers.py`): never pybullet (a real rig runs through here),
of the simulator its errors only; not `pushbot.ui` or `pushbot.cli`.

May import: pushbot_base, hardware, calibration, sim_backend.errors, pushbot.errors, pushbot.net,
pushbot.rig, pushbot.model, pushbot.planning.
"""
