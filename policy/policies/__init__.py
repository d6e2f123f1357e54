"""Every policy kind, one folder each (``bc/``, ``chunk/``, ``lerobot_act/``, ``vinn/``), registered in
``policy.registry`` on import.

Look kinds up here (``kind_for``, ``get``, ``KINDS``): importing this package is what registers them.
"""

from ..registry import KINDS, PolicyKind, get, kind_for, register
from . import bc, chunk, lerobot_act, vinn  # noqa: F401  (registration)

__all__ = ["KINDS", "PolicyKind", "get", "kind_for", "register"]
