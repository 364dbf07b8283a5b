"""The bottom layer: device interfaces and the shared frame/pose types, the error root, the rig
config and the device registry, the safety layer, the RealSense and xArm drivers, and the
atomic-write helper. Imports nothing else of the project's.
"""
