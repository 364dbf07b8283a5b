"""A rig from its config: the devices built through the registry and wrapped in the safety
layer (`build`), the hand-eye run with the arm (`handeye`), the device check (`check`) and one
frame from files to masks (`perceive`).

The rule (checked by `tests/test_layers.py`): `sim_backend` only inside a function, for a
simulated rig.

May import: pushbot_base, hardware, calibration, pushbot.errors.
May import lazily: sim_backend.
"""

#: The board the simulated rig renders (and `calibrate handeye`'s default).
SIM_BOARD = "chessboard:9x6:0.015"
