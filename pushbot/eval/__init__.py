"""Accuracy evaluations behind `pushbot evaluate`: prediction (Table 3), planning (Table 7,
Fig. 15) and perception on the real recordings.

The rule (checked by `tests/test_layers.py`): the library below it, not `bench`, `ui`, `demo`
or `cli`.

May import: pushbot_base, hardware, sim_backend, calibration, pushbot.errors, pushbot.rig,
pushbot.model, pushbot.planning, pushbot.sessions.
"""
