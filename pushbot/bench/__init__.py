"""Speed benchmarks behind `pushbot bench`: the simulator, the affordance map, a planning
decision, perception. May import every other `pushbot` package but `ui` and `cli`.
"""
