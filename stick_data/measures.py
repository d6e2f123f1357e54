"""Small measurements of a trajectory that inspect/check, the suspect finder, stats and the viewer share.

They live apart from ``inspection`` so that ``suspects``, which ``check`` runs, measures with them without
importing the module that imports it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import trajectory as layout

DEFAULT_FPS = 30.0  # the Stick records at 30 fps


def side_record(read: Callable[[], object]) -> dict:
    """A JSON side file as a dict; other writers' files may hold anything, or be damaged."""
    try:
        record = read()
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def trajectory_fps(t: layout.Trajectory, fallback: float = DEFAULT_FPS) -> float:
    """Source frame rate: the metadata copy, else the conversion record, else ``fallback``."""
    for record in (side_record(t.metadata), side_record(t.conversion_info)):
        fps = record.get("fps")
        if isinstance(fps, (int, float)) and not isinstance(fps, bool) and fps > 0:
            return float(fps)
    return fallback


def valid_fraction(depth: np.ndarray) -> np.ndarray:
    """Per-frame fraction of finite, positive pixels of ``(..., rows, cols)`` depth."""
    return np.mean(np.isfinite(depth) & (depth > 0), axis=(-2, -1))
