"""The operator's web UI (viser): the server and its token check, the 3D scene, the panel.

May import `pushbot.sessions` and below; nothing imports it but the CLI and the demo.
"""
