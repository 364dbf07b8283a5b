"""Calibration and perception: boards, intrinsics, hand-eye, the table plane, depth to object
masks, object rotation tracking. May import `hardware`; never `sim_backend` or `pushbot`.
"""
