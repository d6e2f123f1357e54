"""Task registry: ``sim.tasks.make("drawer_open", seed=0)``; ``sim.tasks.names()`` lists them."""

from __future__ import annotations

from .base import Segment, Task
from .door import DoorOpen
from .drawer import DrawerClose, DrawerOpen
from .pick_place import PickPlace
from .switch import SwitchPress

_REGISTRY: dict[str, type[Task]] = {}


def register(cls: type[Task]) -> type[Task]:
    if cls.name in _REGISTRY:
        raise ValueError(f"task {cls.name!r} registered twice")
    _REGISTRY[cls.name] = cls
    return cls


for _cls in (DrawerOpen, DrawerClose, DoorOpen, SwitchPress, PickPlace):
    register(_cls)


def names() -> list[str]:
    return sorted(_REGISTRY)


def make(name: str, seed: int = 0, **kwargs) -> Task:
    try:
        cls = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; available: {', '.join(names())}") from None
    return cls(seed=seed, **kwargs)


__all__ = ["Segment", "Task", "make", "names", "register"]
