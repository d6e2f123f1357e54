"""Stage 1: Stick recordings (Record3D ``.r3d``) -> HoNY dataset folders.

Public pieces: ``r3d`` (reader/writer), ``trajectory`` (the dataset contract), ``pose`` (the
shared pose math), ``image`` (the one frame preprocessing path), ``convert`` (the converter),
``gripper`` (the gripper-opening labeler). The ``stick-data`` CLI lives in ``cli``.
"""

__version__ = "0.1.0"
