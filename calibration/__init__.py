"""Calibration and perception: boards, intrinsics, hand-eye, the table plane, depth to every
object on the table (its masks and pose) and choosing the one to push, object rotation tracking.
May import `hardware` and `pushbot_base`; never `sim_backend` or `pushbot`.
"""
