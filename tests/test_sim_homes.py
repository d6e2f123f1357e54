"""Numbered homes (sim.homes): reproducible from their number, as varied as the docs say, the default home
unchanged, every family solvable by the scripted Stick and the robot's evaluation starts clear of the room."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sim import homes, tasks
from sim.robot_env import EVAL_STARTS, PREFIX, StretchEnv
from sim.stick import StickSim

FAMILIES = tasks.names()

# sha256 (first 16 hex digits) of the scene-seed scenes' MJCF before numbered homes existed: make demo's home
# and every earlier result must not move.
DEFAULT_SCENES = {
    ("door_open", 0): "317f0c5b40fb869e",
    ("door_open", 2): "703150333a7020c5",
    ("drawer_close", 0): "3d7aae289e0cf312",
    ("drawer_close", 2): "0589f28d4d209ecb",
    ("drawer_open", 0): "3d7aae289e0cf312",
    ("drawer_open", 2): "0589f28d4d209ecb",
    ("pick_place", 0): "1a711b9837d22587",
    ("pick_place", 2): "2e8c9db9c543823e",
    ("switch_press", 0): "c915d72d331a445f",
    ("switch_press", 2): "7580bff101266a81",
}


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_the_scene_seed_homes_are_unchanged():
    for (name, seed), digest in DEFAULT_SCENES.items():
        task = tasks.make(name, seed=seed)
        assert task.home is None
        assert _sha(task.parts().xml()) == digest, (name, seed)


@pytest.mark.parametrize("name", FAMILIES)
def test_a_home_number_gives_one_mjcf(name):
    a, b = tasks.make(name, home=7).parts().xml(), tasks.make(name, home=7).parts().xml()
    assert a == b
    assert tasks.make(name, home=8).parts().xml() != a
    assert tasks.make(name, home=7).parts().xml() != tasks.make(name, seed=7).parts().xml()
    mujoco.MjModel.from_xml_string(a)  # compiles


def test_the_drawer_families_share_their_homes_drawer_and_the_room_is_the_homes():
    opening, closing = tasks.make("drawer_open", home=3), tasks.make("drawer_close", home=3)
    assert (opening.w, opening.d, opening.height, opening.handle) == (
        closing.w,
        closing.d,
        closing.height,
        closing.handle,
    )
    assert opening.initial_open == 0 and 0.14 <= closing.initial_open <= 0.18
    door = tasks.make("door_open", home=3)
    assert np.allclose(door.body_rgb, opening.body_rgb)  # the home's cabinet finish
    assert door.home.wall_paint == opening.home.wall_paint


def test_homes_vary_what_differs_between_homes():
    n = 60
    rooms = [homes.Home.draw(h) for h in range(n)]
    assert len({r.wall_paint for r in rooms}) >= 8 and len({r.floor_kind for r in rooms}) == 4
    assert len({r.cabinet_finish for r in rooms}) >= 8 and len({r.handle_finish for r in rooms}) == 5
    kelvin = [r.lamp_kelvin for r in rooms]
    assert min(kelvin) < 3100 and max(kelvin) > 6100 and all(2700 <= k <= 6500 for k in kelvin)
    gains = [r.lamp_gain for r in rooms]
    assert min(gains) < 0.75 and max(gains) > 1.35 and all(1 / 1.6 <= g <= 1.6 for g in gains)
    assert 0.15 <= np.mean([not r.lamp_shadows for r in rooms]) <= 0.45  # shadows off in ~30 % of the homes
    assert 0.35 <= np.mean([r.sun is not None for r in rooms]) <= 0.65
    drawers = [tasks.make("drawer_open", home=h) for h in range(n)]
    widths = [2 * t.w for t in drawers]
    assert min(widths) < 0.45 and max(widths) > 0.63
    assert {t.handle["shape"] for t in drawers} == {"round", "square", "slim"}
    assert {len(t.units) for t in drawers} == {0, 1, 2} and {t.lower_fronts for t in drawers} == {0, 1, 2, 3}
    doors = [tasks.make("door_open", home=h) for h in range(n)]
    assert min(t.width for t in doors) < 0.35 and max(t.width for t in doors) > 0.45
    tables = [tasks.make("pick_place", home=h) for h in range(n)]
    assert {t.legs for t in tables} == {"four legs", "pedestal", "trestle"}
    switches = [tasks.make("switch_press", home=h) for h in range(n)]
    assert 0.3 <= np.mean([t.socket for t in switches]) <= 0.7
    furniture, clutter = [], []
    for t in drawers:
        t.parts()
        furniture.append(t.home.furniture_kinds)
        clutter.append(t.clutter)
    assert all(2 <= len(f) <= 5 for f in furniture) and len({k for f in furniture for k in f}) == 7
    assert min(clutter) == 0 and max(clutter) >= 3


@pytest.mark.parametrize("name", FAMILIES)
def test_furniture_stands_clear_of_the_fixture_the_robots_zone_and_each_other(name):
    for h in range(30):
        task = tasks.make(name, home=h)
        fixture = task.world_footprint()
        pieces = task.home.furniture(fixture)
        for i, p in enumerate(pieces):
            assert not p.footprint.overlaps(fixture, 0.05), (name, h, p.kind)
            assert np.all(np.abs(p.footprint.corners()[:, 0]) <= task.home.half_x + 1e-6)
            assert np.all(p.footprint.corners()[:, 1] <= task.home.back_y + 1e-6)
            assert not any(p.footprint.overlaps(q.footprint) for q in pieces[i + 1 :])


def test_evaluation_homes_are_refused():
    homes.refuse_eval_homes([0, 1, 999, 1020])
    with pytest.raises(ValueError, match="1000, 1001 are evaluation homes"):
        homes.refuse_eval_homes(range(998, 1002))


def _stick_solves(name: str, home: int, start_index: int) -> tuple[bool, float | None]:
    task = tasks.make(name, seed=home, home=home, shadows=False)
    start = task.stick_starts()[start_index]
    sim = StickSim(task, start, render=False)
    result = sim.play(task.expert(start, np.random.default_rng([home, start_index])), start)
    return result.success, result.final_state


def _fixture_subtree(model: mujoco.MjModel, roots: tuple[str, ...]) -> set[int]:
    ids = {model.body(r).id for r in roots}
    out = set()
    for b in range(model.nbody):
        c = b
        while c:
            if c in ids:
                out.add(b)
                break
            c = model.body_parentid[c]
    return out


def robot_collisions(name: str, home: int) -> list[tuple[int, float, str]]:
    """(start, arm reach, room geom) for each evaluation start where a robot collision geom comes within 5 mm of
    anything in the room but the fixture and the floor, at the start and with the arm reaching 4 cm short of the
    grasp. Measured with ``mj_geomDistance``: MuJoCo never reports contacts between two bodies fixed to the world
    (the robot's base is one)."""
    env = StretchEnv(tasks.make(name, seed=home, home=home, shadows=False), render=False)
    m = env.model
    robot = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.startswith(PREFIX) and m.geom_contype[g]]
    fixture = _fixture_subtree(m, env.task.fixture_bodies)
    room = [g for g in range(m.ngeom) if not m.body(m.geom_bodyid[g]).name.startswith(PREFIX)
            and m.geom_bodyid[g] not in fixture and m.geom(g).name != "floor" and m.geom_contype[g]]  # fmt: skip
    hits = []
    fromto = np.zeros(6)
    for i in range(len(EVAL_STARTS)):
        for reach in (0.0, env.task.start_distance - 0.04):
            s = env.start_state(i)
            env.reset(joints=replace(s, arm=s.arm + reach))
            for g in room:
                if any(mujoco.mj_geomDistance(m, env.data, r, g, 0.05, fromto) < 0.005 for r in robot):
                    hits.append((i, reach, m.geom(g).name or m.body(m.geom_bodyid[g]).name))
    env.close()
    return hits


def test_the_room_check_sees_a_box_where_the_robot_stands():
    task = tasks.make("drawer_open", seed=1, home=1, shadows=False)
    with StretchEnv(task, render=False) as env:
        base = env.data.xpos[env.model.body(PREFIX + "base_link").id].copy()
    assert robot_collisions("drawer_open", 1) == []
    original = tasks.make

    def with_probe(*args, **kwargs):
        t = original(*args, **kwargs)
        t.scene_edits.append(lambda parts: parts.worldbody.append(
            f'    <geom name="probe" type="box" pos="{base[0]:.3f} {base[1]:.3f} 0.2" size="0.05 0.05 0.05"/>'))  # fmt: skip
        return t

    tasks.make = with_probe
    try:
        assert {h[2] for h in robot_collisions("drawer_open", 1)} == {"probe"}
    finally:
        tasks.make = original


@pytest.mark.parametrize("name", FAMILIES)
def test_every_family_is_solvable_and_reachable_in_homes(name):
    """A few homes in the quick suite; test_many_homes_are_solvable_and_reachable (slow) goes through 40."""
    for h in (0, 5, 11):
        ok, final = _stick_solves(name, h, h % 25)
        assert ok, (name, h, final)
        assert robot_collisions(name, h) == [], (name, h)


@pytest.mark.slow
@pytest.mark.parametrize("name", FAMILIES)
def test_many_homes_are_solvable_and_reachable(name):
    """The first 40 training homes, and the held-out homes the zero-shot tables score in (docs/results.md)."""
    numbers = [*range(40), *homes.EVAL_HOMES[:5]]
    failed = [(h, i) for h in numbers for i in (0, 12, 24) if not _stick_solves(name, h, i)[0]]
    assert failed == []
    blocked = {h: robot_collisions(name, h) for h in numbers}
    assert {h: c for h, c in blocked.items() if c} == {}
