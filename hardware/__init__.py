"""The device layer: device interfaces and the shared frame/pose types, the error root, the rig
config and the device registry, the safety layer, the RealSense and xArm drivers. Imports only
`pushbot_base` of the project's.
"""
