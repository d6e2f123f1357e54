"""Cameras behind ``robot_server.interfaces.Camera``: the iPhone over USB (``record3d``) and a recorded
``.r3d`` replayed (``replay``); the simulated wrist camera lives in ``backends.sim``. Chosen by
``camera=`` through ``robot_server.registry``."""
