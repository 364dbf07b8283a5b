"""The operator's web UI (viser): the server and its token check, the 3D scene, the panel.

The rule (checked by `tests/test_layers.py`): `pushbot.sessions` and below, not the simulator;
nothing imports it but the CLI and the demo.

May import: pushbot_base, hardware, calibration, pushbot.errors, pushbot.net, pushbot.rig,
pushbot.model, pushbot.planning, pushbot.sessions.
"""
