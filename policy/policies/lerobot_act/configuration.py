"""The settings of ``method=lerobot_act``: LeRobot's own ACT, trained by LeRobot, run in LeRobot's environment."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LeRobotACTConfig:
    name: str = "lerobot_act"
    # The LeRobot venv's Python; None: $LEROBOT_VENV/bin/python, else .venv-lerobot/bin/python in the repository
    # (a path in a checkpoint would tie it to one machine).
    python: str | None = None
    # Frames between two rows of ACT's action chunk in training (train_lerobot.py --stride): the frames one
    # action spans (the export's --action-steps, our data.k), so row j is the robot's step j from now.
    action_stride: int = 8
    # A step the LeRobot process does not answer within this raises LeRobotUnavailable (a hung child ends the run).
    timeout_s: float = 60.0
    # Loading torch and the weights in the LeRobot process.
    start_timeout_s: float = 600.0
