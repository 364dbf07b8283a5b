"""Intrinsics, hand-eye, table plane, reprojection to object masks, object pose tracking."""
