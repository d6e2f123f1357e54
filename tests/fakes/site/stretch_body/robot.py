"""``stretch_body.robot`` for a subprocess: the fake ``Robot`` of ``fakes.stretch_body``; the environment
variable ``FAKE_STRETCH_HOMED=0`` makes it an un-homed robot (a test control, no part of stretch_body)."""

import os

from fakes import stretch_body


class Robot(stretch_body.Robot):
    def __init__(self):
        super().__init__()
        self.world.homed = os.environ.get("FAKE_STRETCH_HOMED", "1") == "1"


__all__ = ["Robot"]
