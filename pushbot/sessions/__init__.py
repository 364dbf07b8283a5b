"""Recorded sessions on a rig: the append-only session log, the prior-push and trial runners,
their observers, the operator's controls (a worker thread, e-stop), the rerun recording, and
sessions read back as data (imported as shards, exported).

The rule (checked by `tests/test_layers.py`): never pybullet (a real rig runs through here),
of the simulator its errors and the dataset format only; not `pushbot.ui` or `pushbot.cli`.

May import: pushbot_base, hardware, calibration, sim_backend.errors, sim_backend.shards,
pushbot.errors, pushbot.net, pushbot.rig, pushbot.model, pushbot.planning.
"""
