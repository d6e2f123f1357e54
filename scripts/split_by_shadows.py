"""Split `dobbe eval --conditions` episodes by whether that day's render had shadows.

    .venv/bin/python scripts/split_by_shadows.py CELL RESULTS_DIR [RESULTS_DIR ...]

CELL is the evaluated cell (``lighting``, ``another_day``, ...); each RESULTS_DIR holds its ``episode_*.json``
(``<out>/<cell>`` of ``dobbe eval``, ``<variant>/conditions/<cell>`` of ``dobbe claims``). The draws are
replayed from the run's scene seed and each episode's index, exactly as ``dobbe.trials`` drew them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def shadows_by_episode(task: str, seed: int, cell: str, indices: list[int]) -> dict[int, bool]:
    import sim  # noqa: F401  (first: chooses MuJoCo's GL backend)
    from sim import conditions

    parsed = conditions.parse_cell(cell)
    return {i: bool(conditions.episode_env(task, seed, parsed.conditions, [seed, i]).camera.shadows) for i in indices}


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    cell, folders = argv[0], [Path(a) for a in argv[1:]]
    for folder in folders:
        run = json.loads((folder.parent / "run.json").read_text())
        episodes = [json.loads(p.read_text()) for p in sorted(folder.glob("episode_*.json"))]
        shadows = shadows_by_episode(run["task"], int(run["seed"]), cell, [e["index"] for e in episodes])
        on = [e["success"] for e in episodes if shadows[e["index"]]]
        off = [e["success"] for e in episodes if not shadows[e["index"]]]
        print(f"{folder}: shadows on {sum(on)}/{len(on)}, off {sum(off)}/{len(off)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
