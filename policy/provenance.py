"""Where a policy's demonstrations come from: the simulated scenes (task and scene seed) and numbered homes
(task and home, ``sim.homes``) its dataset was recorded in, read from the trajectories' ``metadata.json``
(``stick-data convert`` copies the recording's metadata, and the simulated Stick writes ``{"simulator": {"task",
"seed"}}`` or ``{"simulator": {"task", "home"}}`` into it). A checkpoint stores them under ``provenance``;
``robot-server run robot=sim`` evaluates in that scene (or one of those homes) unless told otherwise."""

from __future__ import annotations

import json
import os
from pathlib import Path

from stick_data.trajectory import METADATA, files_named


def of_dataset(root: str | Path | list) -> dict:
    """``{"dataset": root, "sim_scenes": [{"task", "seed"}, ...], "sim_homes": [{"task", "home"}, ...]}`` (sorted,
    each once; both empty for phone data). ``root`` may be a list of roots (``data.root``'s form). Symbolic links
    are followed: a corpus subset is often one."""
    roots = [root] if isinstance(root, str | os.PathLike) else list(root)
    found: dict[str, set] = {"seed": set(), "home": set()}
    for f in (f for r in roots for f in files_named(r, METADATA)):
        try:
            sim = json.loads(f.read_text()).get("simulator")
        except (OSError, ValueError):
            continue
        for key, seen in found.items():
            if isinstance(sim, dict) and key in sim:
                seen.add((str(sim.get("task", "")), int(sim[key])))
    return {"dataset": str(root) if len(roots) == 1 else [str(r) for r in roots],
            "sim_scenes": [{"task": t, "seed": s} for t, s in sorted(found["seed"])],
            "sim_homes": [{"task": t, "home": h} for t, h in sorted(found["home"])]}  # fmt: skip


def _provenance(payload: dict) -> dict:
    prov = payload.get("provenance")
    if prov is None:  # older checkpoints: read through the dataset they name
        root = (payload.get("config") or {}).get("data", {}).get("root")
        roots = [root] if isinstance(root, str) else root if isinstance(root, list) else []
        prov = of_dataset(roots) if roots and all(Path(r).is_dir() for r in roots) else {}
    return prov


def sim_scene(payload: dict, task: str | None = None) -> int | None:
    """The scene seed a checkpoint's demonstrations were recorded in (for ``task`` when given), or None when
    there is none or more than one. Checkpoints without ``provenance`` are read through their dataset."""
    prov = _provenance(payload)
    seeds = {s["seed"] for s in prov.get("sim_scenes", []) if task is None or s["task"] in ("", task)}
    return seeds.pop() if len(seeds) == 1 else None


def sim_homes(payload: dict, task: str | None = None) -> list[int]:
    """The numbered homes a checkpoint's demonstrations were recorded in (for ``task`` when given), sorted."""
    prov = _provenance(payload)
    return sorted({h["home"] for h in prov.get("sim_homes", []) if task is None or h["task"] in ("", task)})


def recorded_scene(checkpoint_path: str | Path, task: str | None = None) -> int | None:
    """``sim_scene`` of a checkpoint file; None when it cannot be read or names no single scene."""
    from . import checkpoint

    try:
        return sim_scene(checkpoint.read(checkpoint_path), task)
    except (ValueError, KeyError, TypeError):
        return None


def recorded_homes(checkpoint_path: str | Path, task: str | None = None) -> list[int]:
    """``sim_homes`` of a checkpoint file; empty when it cannot be read or names none."""
    from . import checkpoint

    try:
        return sim_homes(checkpoint.read(checkpoint_path), task)
    except (ValueError, KeyError, TypeError):
        return []
