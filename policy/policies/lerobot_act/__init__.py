"""LeRobot's own ACT beside our kinds: ``configuration`` (its settings), ``kind`` (the registered ``PolicyKind``),
``process`` (ACT in the LeRobot venv as a child process), ``make_checkpoint`` (our checkpoint pointing at LeRobot's
``pretrained_model`` folder). ``train_lerobot.py`` and ``serve_lerobot.py`` are run by the LeRobot venv's Python,
never imported here."""

from .configuration import LeRobotACTConfig
from .kind import LeRobotACT, LeRobotACTActor
from .process import LeRobotProcess, LeRobotUnavailable

__all__ = ["LeRobotACT", "LeRobotACTActor", "LeRobotACTConfig", "LeRobotProcess", "LeRobotUnavailable"]
