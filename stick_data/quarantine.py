"""Demos set aside by ``stick-data check --quarantine``: moved, never deleted, and never converted again.

A quarantined trajectory lives at ``<root>/.quarantine/<Task>/<Home>/<Env>[_val]/<recording>/`` with a
``quarantine.json`` of the reasons. The folder is hidden, so no stage reads it as a trajectory, and
``stick-data convert`` skips a recording whose trajectory is there: rerunning the conversion does not
bring a bad demo back. To use one again, move its folder back to where it was.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

QUARANTINE_DIR = ".quarantine"
REASONS = "quarantine.json"


def quarantine_folder(root: str | os.PathLike, folder: str | os.PathLike) -> Path:
    """Where the trajectory at ``folder`` (under ``root``) goes when it is quarantined."""
    root = Path(root)
    return root / QUARANTINE_DIR / Path(folder).relative_to(root)


def is_quarantined(root: str | os.PathLike, folder: str | os.PathLike) -> bool:
    return (quarantine_folder(root, folder) / REASONS).is_file()


def quarantine(root: str | os.PathLike, folder: str | os.PathLike, reasons: list[str]) -> Path:
    """Move the trajectory aside with its reasons (written first, so a moved folder always says why).
    A folder quarantined before under the same name is kept: the new one gets a numbered name."""
    folder = Path(folder)
    target = quarantine_folder(root, folder)
    (folder / REASONS).write_text(json.dumps({"reasons": reasons, "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                              "from": str(folder)}, indent=1) + "\n")  # fmt: skip
    target.parent.mkdir(parents=True, exist_ok=True)
    final, n = target, 1
    while final.exists():
        final, n = target.with_name(f"{target.name}.{n}"), n + 1
    os.rename(folder, final)
    return final
