"""Parts the fixtures of numbered homes share (here, not in sim.tasks: every task's simulator fingerprint covers
the modules outside sim.tasks): bar handles of several shapes and the cabinet units beside a
fixture (a kitchen run: same height, depth and finish, a shut door with a handle each)."""

from __future__ import annotations

import numpy as np


def handle_geoms(handle: dict, centre: np.ndarray, standoff: float, axis: str, name: str | None = None) -> list[str]:
    """A bar handle centred at ``centre`` (fixture-part frame), along ``axis`` ("x" across, "z" up), on two posts
    that reach back ``standoff`` to the surface it is screwed to (at ``centre``'s y + ``standoff``)."""
    shape, half, r = handle["shape"], handle["half_length"], handle["radius"]
    u = np.array([1.0, 0.0, 0.0]) if axis == "x" else np.array([0.0, 0.0, 1.0])
    a, b = centre - half * u, centre + half * u
    named = f'name="{name}" ' if name else ""
    if shape == "square":
        size = (half, r, r) if axis == "x" else (r, r, half)
        bar = f'<geom {named}type="box" pos="{_v(centre)}" size="{_v(size)}" material="handle_mat" friction="1.5"/>'
    else:
        bar = f'<geom {named}type="capsule" fromto="{_v(a)} {_v(b)}" size="{r:.4f}" material="handle_mat" friction="1.5"/>'
    posts = []
    for sign in (-1, 1):
        p = centre + sign * (half - 0.01) * u
        back = p + np.array([0.0, standoff, 0.0])
        posts.append(
            f'<geom type="cylinder" fromto="{_v(p)} {_v(back)}" size="{max(0.004, 0.65 * r):.4f}" material="handle_mat"/>'
        )
    return [bar, *posts]


def _v(x) -> str:
    return " ".join(f"{float(v):.4f}" for v in x)


def neighbours(rng: np.random.Generator, fixture_half_width: float) -> list[dict]:
    """0-2 units beside the fixture, each 36-60 cm wide, on its left (-1) or right (+1)."""
    units = []
    for side in (-1, 1):
        if rng.random() < 0.45:
            units.append({"side": side, "w": rng.uniform(0.18, 0.3), "handle_x": rng.uniform(0.6, 0.8)})
    return units


def _unit_centres(units: list[dict], w: float) -> list[tuple[dict, float]]:
    out, edge = [], {-1: -w, 1: w}
    for u in units:
        c = edge[u["side"]] + u["side"] * u["w"]
        edge[u["side"]] += u["side"] * 2 * u["w"]
        out.append((u, c))
    return out


def add_units(units: list[dict], w: float, d: float, h: float, handle: dict, standoff: float,
              front_mat: str = "drawer_mat") -> str:  # fmt: skip
    """MJCF geoms (inside the fixture's body) of the units beside it: a carcass and a shut door with a vertical
    handle near its free edge."""
    lines = []
    for u, c in _unit_centres(units, w):
        uw = u["w"]
        lines += [
            f'      <geom type="box" pos="{c:.4f} {d:.4f} {h / 2:.4f}" size="{uw - 0.002:.4f} {d:.4f} {h / 2:.4f}" material="cabinet_mat"/>',
            f'      <geom type="box" pos="{c:.4f} -0.01 {h / 2 + 0.02:.4f}" size="{uw - 0.006:.4f} 0.01 {h / 2 - 0.04:.4f}" material="{front_mat}"/>',
        ]  # fmt: skip
        hx = c - u["side"] * uw * u["handle_x"]  # near the edge away from the fixture
        vertical = {**handle, "half_length": min(0.08, h / 4)}
        lines += [
            "      " + g for g in handle_geoms(vertical, np.array([hx, -0.02 - standoff, 0.62 * h]), standoff, "z")
        ]
    return "\n".join(lines)


def unit_tops(units: list[dict], w: float, d: float, h: float) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(np.array([c, d, h]), np.array([u["w"] - 0.01, d - 0.01])) for u, c in _unit_centres(units, w)]
