"""Fakes of the hardware SDK modules (the only things faked in pushbot's tests)."""
