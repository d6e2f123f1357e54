"""The MuJoCo Stretch of ``sim`` (``robot=sim``): imported only when the registry picks it."""

from .robot import SimRobot, make_robot, scene_seed

__all__ = ["SimRobot", "make_robot", "scene_seed"]
