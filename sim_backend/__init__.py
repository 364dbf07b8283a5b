"""The simulator: the pybullet push world, the shape library, quasi-static mechanics, the SimPush
generator and the simulated devices (their configs registered into the device registry). May
import `hardware`; never `calibration` or `pushbot`. `planar`, `geometry`, `shapes`, `properties`
and `errors` do not import pybullet.
"""
