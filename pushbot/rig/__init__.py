"""A rig from its config: the devices built through the registry and wrapped in the safety
layer (`build`), the hand-eye run with the arm (`handeye`), the device check (`check`) and one
frame from files to masks (`perceive`).

May import `hardware` and `calibration`; `sim_backend` only lazily, for a simulated rig.
"""

#: The board the simulated rig renders (and `calibrate handeye`'s default).
SIM_BOARD = "chessboard:9x6:0.015"
