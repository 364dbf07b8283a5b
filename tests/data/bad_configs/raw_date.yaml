camera:
  type: sim
  seed: 2024-01-01
