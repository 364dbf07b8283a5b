"""Accuracy evaluations behind `pushbot evaluate`: prediction (Table 3), planning (Table 7,
Fig. 15) and perception on the real recordings. May import every other `pushbot` package but
`ui` and `cli`.
"""
