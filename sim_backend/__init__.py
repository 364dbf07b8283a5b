"""The simulator: the pybullet push world, the shape library, quasi-static mechanics, the SimPush
generator and the simulated devices (their configs registered into the device registry). May
import `hardware` and `pushbot_base`; never `calibration` or `pushbot`. `planar`, `geometry`,
`shapes`, `properties`, `quasistatic`, `quasistatic_batch`, `shards` and `errors` do not import
pybullet.
"""
