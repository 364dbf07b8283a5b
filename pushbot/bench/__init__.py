"""Speed benchmarks behind `pushbot bench`: the simulator, the affordance map, a planning
decision, perception.

The rule (checked by `tests/test_layers.py`): the library below it and `eval` (its frames), not
`ui`, `demo` or `cli`.

May import: pushbot_base, hardware, sim_backend, calibration, pushbot.errors, pushbot.rig,
pushbot.model, pushbot.planning, pushbot.sessions, pushbot.eval.
"""
