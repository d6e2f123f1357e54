"""The real Stretch 2/3 through Hello Robot's ``stretch_body`` (``robot=stretch``): ``config`` (the
``stretch:`` settings, checked), ``robot`` (``StretchBodyRobot``, the factory)."""

from .config import StretchBodyConfig, config_from_section
from .robot import StretchBodyRobot, make_robot

__all__ = ["StretchBodyConfig", "StretchBodyRobot", "config_from_section", "make_robot"]
