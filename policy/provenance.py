"""Where a policy's demonstrations come from: the simulated scenes (task and scene seed) its dataset was recorded
in, read from the trajectories' ``metadata.json`` (``stick-data convert`` copies the recording's metadata, and the
simulated Stick writes ``{"simulator": {"task", "seed"}}`` into it). A checkpoint stores them under
``provenance``; ``robot-server run robot=sim`` evaluates in that scene unless told otherwise."""

from __future__ import annotations

import json
from pathlib import Path

METADATA = "metadata.json"


def of_dataset(root: str | Path) -> dict:
    """``{"dataset": root, "sim_scenes": [{"task", "seed"}, ...]}`` (sorted, each once; empty for phone data)."""
    scenes = set()
    for f in Path(root).rglob(METADATA):
        try:
            sim = json.loads(f.read_text()).get("simulator")
        except (OSError, ValueError):
            continue
        if isinstance(sim, dict) and "seed" in sim:
            scenes.add((str(sim.get("task", "")), int(sim["seed"])))
    return {"dataset": str(root), "sim_scenes": [{"task": t, "seed": s} for t, s in sorted(scenes)]}


def sim_scene(payload: dict, task: str | None = None) -> int | None:
    """The scene seed a checkpoint's demonstrations were recorded in (for ``task`` when given), or None when
    there is none or more than one. Checkpoints without ``provenance`` are read through their dataset."""
    prov = payload.get("provenance")
    if prov is None:
        root = (payload.get("config") or {}).get("data", {}).get("root")
        prov = of_dataset(root) if root and Path(root).is_dir() else {"sim_scenes": []}
    seeds = {s["seed"] for s in prov.get("sim_scenes", []) if task is None or s["task"] in ("", task)}
    return seeds.pop() if len(seeds) == 1 else None


def recorded_scene(checkpoint_path: str | Path, task: str | None = None) -> int | None:
    """``sim_scene`` of a checkpoint file; None when it cannot be read or names no single scene."""
    from . import checkpoint

    try:
        return sim_scene(checkpoint.read(checkpoint_path), task)
    except (ValueError, KeyError, TypeError):
        return None
