"""Robots behind ``robot_server.interfaces.Robot``, a folder each (its settings and its implementation):
``sim`` (the MuJoCo Stretch) and ``stretch`` (stretch_body), chosen by ``robot=`` through
``robot_server.registry``, which imports ``sim`` only for ``robot=sim``."""
