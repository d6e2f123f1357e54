"""Where a policy's demonstrations come from: the simulated scenes (task and scene seed) and numbered homes
(task and home, ``sim.homes``) its dataset was recorded in, read from the trajectories' ``metadata.json``
(``stick-data convert`` copies the recording's metadata, and the simulated Stick writes ``{"simulator": {"task",
"seed"}}`` or ``{"simulator": {"task", "home"}}`` into it). A checkpoint stores them under ``provenance``;
``robot-server run robot=sim`` evaluates in that scene (or one of those homes) unless told otherwise. A policy
fine-tuned from pretrained weights also stores, under ``provenance["encoder"]``, what the encoder file says of
its own pretraining frames (``hpr_pretrain`` writes it): a home is only unseen when neither saw it."""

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


def of_encoder(encoder_file: dict, source: str | Path) -> dict:
    """``{"weights": source, "sim_scenes", "sim_homes"}`` from a loaded encoder file's ``info["provenance"]``;
    only ``{"weights": source}`` when the file does not say (the paper's HPR weights, an export whose pretraining
    data was gone): unknown, which no check can read as "saw nothing"."""
    info = encoder_file.get("info") if isinstance(encoder_file, dict) else None
    prov = info.get("provenance") if isinstance(info, dict) else None
    out: dict = {"weights": str(source)}
    if isinstance(prov, dict):
        out.update({key: list(prov.get(key) or []) for key in ("sim_scenes", "sim_homes")})
    return out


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


def seen_homes(payload: dict) -> dict[str, list[int]]:
    """The numbered homes, of any task, that went into a checkpoint: ``{"demonstrations": [...], "encoder":
    [...]}`` (the encoder's pretraining frames; empty when it was not pretrained or its file did not say). A home
    seen in any task counts: its rooms, materials and light are the same for every task."""
    prov = _provenance(payload)
    encoder = prov.get("encoder") or {}
    return {"demonstrations": sorted({h["home"] for h in prov.get("sim_homes", [])}),
            "encoder": sorted({h["home"] for h in encoder.get("sim_homes", [])})}  # fmt: skip


def seen_among(seen: dict[str, list[int]], homes) -> dict[str, list[int]]:
    """Of ``seen_homes``' lists, the ``homes`` each saw (sorted), for the sources that saw any: where a score
    in ``homes`` would not be zero-shot."""
    wanted = set(homes)
    return {source: sorted(wanted & set(found)) for source, found in seen.items() if wanted & set(found)}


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


def recorded_seen_homes(checkpoint_path: str | Path) -> dict[str, list[int]]:
    """``seen_homes`` of a checkpoint file; empty lists when it cannot be read."""
    from . import checkpoint

    try:
        return seen_homes(checkpoint.read(checkpoint_path))
    except (ValueError, KeyError, TypeError):
        return {"demonstrations": [], "encoder": []}
