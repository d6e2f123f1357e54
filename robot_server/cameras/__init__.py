"""Cameras behind ``robot_server.interfaces.Camera``, a folder each: the iPhone over USB (``record3d``), a
recorded ``.r3d`` replayed (``replay``) and the simulated robot's wrist iPhone (``sim``, which imports the
simulator). Chosen by ``camera=`` through ``robot_server.registry``, which imports only the one chosen."""
