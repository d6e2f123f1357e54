"""``stretch_body.robot`` for a subprocess: the fake ``Robot`` of ``fakes.stretch_body``."""

from fakes.stretch_body import Robot

__all__ = ["Robot"]
