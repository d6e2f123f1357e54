"""Stage 3: RGB-D behaviour cloning (and VINN) fine-tuned per task from a HoNY dataset.

``policy.load(path)`` returns a ``Policy`` whose ``act(rgb, depth)`` gives the next relative
camera motion and gripper opening; it is the only way the robot side reads a checkpoint.
Training: ``policy-train`` (``policy.train``); offline evaluation: ``policy-eval``.
"""

from .runtime import Policy, load

__all__ = ["Policy", "load"]
