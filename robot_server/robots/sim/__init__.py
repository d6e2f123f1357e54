"""The MuJoCo Stretch of ``sim`` (``robot=sim``): imported only when the registry picks it."""

from .robot import SimRobot, make_robot, scene_seed, sim_scene

__all__ = ["SimRobot", "make_robot", "scene_seed", "sim_scene"]
