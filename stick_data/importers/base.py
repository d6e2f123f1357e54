"""What every importer is built from: its options, the ``Importer`` record it registers under its layout name, and
the helpers they share. Apart from the package so the importers register here without importing the module that
imports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .. import trajectory as layout
from .writer import ImportFailure, TrajectoryData


class Skipped(Exception):
    """A unit that is fine but should not be imported (e.g. a demo its recorder marked failed)."""


@dataclass(frozen=True)
class ImportOptions:
    out: Path
    task: str | None = None  # folder names for sources that do not lay them out themselves
    home: str | None = None
    env: str | None = None
    val: bool = False
    overwrite: bool = False
    include_failures: bool = False  # stretch_ai: also demos whose success.txt says Failure
    axis_change: str | None = None  # dobbe: the P of folders that do not record it

    def key(self, name: str, where: Path) -> layout.TrajectoryKey:
        missing = [flag for flag, v in (("--task", self.task), ("--home", self.home), ("--env", self.env)) if not v]
        if missing:
            raise ImportFailure(
                f"{where}: not at <Task>/<Home>/<Env>/<name> under the source; give {', '.join(missing)}"
            )
        return layout.TrajectoryKey(self.task, self.home, self.env, name, self.val)


@dataclass(frozen=True)
class Importer:
    find: Callable[[Path], list]  # units of work under a source folder
    describe: Callable[[object], str]  # how a unit is named in messages
    load: Callable[[object, Path, ImportOptions], TrajectoryData]
    detect: Callable[[Path], bool]


IMPORTERS: dict[str, Importer] = {}


def register_importer(name: str, importer: Importer) -> None:
    IMPORTERS[name] = importer


def key_from_path(folder: Path, src: Path, options: ImportOptions) -> layout.TrajectoryKey:
    """Task/Home/Env/name from a source laid out like ours (4 levels under ``src``), else the options."""
    try:
        parts = folder.relative_to(src).parts
    except ValueError:
        parts = ()
    if len(parts) == 4 and not any(p.startswith(".") for p in parts):
        task, home, env, name = parts
        val = env.endswith(layout.VAL_SUFFIX)
        return layout.TrajectoryKey(options.task or task, options.home or home,
                                    env[: -len(layout.VAL_SUFFIX)] if val else env, name, val or options.val)  # fmt: skip
    return options.key(folder.name, folder)
