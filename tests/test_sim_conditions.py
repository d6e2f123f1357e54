"""'Another day in the same home' (sim.conditions): each condition changes what it names, within its stated
range, drawn from the episode's seed; at severity 0 the scene is the nominal one; the nominal scene is the
one the demonstrations were recorded in."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import sim  # noqa: F401  (first: MuJoCo's GL backend)
from sim import conditions
from sim.conditions import episode_env, kelvin_rgb, parse, parse_cell
from sim.robot_env import StretchEnv
from stick_data import pose

SIZE = (160, 120)


def frame(env, start: int = 3):
    obs = env.reset(start)
    return obs.rgb.astype(np.int16), obs.depth


@pytest.fixture(scope="module")
def nominal():
    with StretchEnv("drawer_open", seed=0, rgb_size=SIZE) as env:
        rgb, depth = frame(env)
        yield {"rgb": rgb, "depth": depth, "base": env.base_pose.copy(), "wrist": env.wrist,
               "cabinet": env.data.xpos[env.model.body("cabinet").id].copy()}  # fmt: skip


def cell_env(text: str, draw=(0, 3), task: str = "drawer_open"):
    return episode_env(task, 0, parse_cell(text).conditions, list(draw), rgb_size=SIZE)


def test_the_registry_names_every_condition_and_parses_cells():
    assert conditions.names() == ["lighting", "fixture_moved", "distractors", "camera", "depth_lidar",
                                  "depth_reflective", "mount", "start_noise"]  # fmt: skip
    assert [c.label for c in parse("all")] == ["nominal", *conditions.names()]
    cell = parse_cell("lighting+mount@0.5")
    assert [(c.name, c.severity) for c in cell.conditions] == [("lighting", 1.0), ("mount", 0.5)]
    assert [c.name for c in parse_cell("another_day@0.3").conditions] == conditions.names()
    with pytest.raises(ValueError, match="unknown condition 'sunshine'; available: nominal, lighting"):
        parse("nominal,sunshine")
    with pytest.raises(ValueError, match="severity"):
        parse_cell("mount@-1")
    with pytest.raises(ValueError, match="twice"):
        parse_cell("another_day+lighting")


def test_the_nominal_cell_is_the_demonstrations_scene(nominal):
    with cell_env("nominal") as env:
        rgb, depth = frame(env)
    assert np.array_equal(rgb, nominal["rgb"]) and np.array_equal(depth, nominal["depth"])


@pytest.mark.parametrize("name", conditions.names())
def test_severity_zero_changes_nothing_and_severity_one_changes_the_episode(name, nominal):
    with cell_env(f"{name}@0") as env:
        rgb, depth = frame(env)
    assert np.abs(rgb - nominal["rgb"]).max() <= 1 and np.allclose(depth, nominal["depth"], atol=1e-4), name
    with cell_env(name) as env:
        rgb, depth = frame(env)
    changed = np.abs(rgb - nominal["rgb"]).mean() > 0.5 or not np.allclose(
        depth, nominal["depth"], atol=1e-3, equal_nan=True
    )
    if name == "distractors":  # out of this start's view at times: the scene itself must hold them
        changed = changed or any(env.model.body(i).name.startswith("distractor_") for i in range(env.model.nbody))
    assert changed, name


def test_draws_repeat_with_the_seed_and_differ_between_episodes():
    with (
        cell_env("another_day", (0, 5)) as a,
        cell_env("another_day", (0, 5)) as b,
        cell_env("another_day", (0, 6)) as c,
    ):
        fa, fb, fc = frame(a), frame(b), frame(c)
    assert np.array_equal(fa[0], fb[0]) and np.array_equal(fa[1], fb[1], equal_nan=True)
    assert np.abs(fa[0] - fc[0]).mean() > 1


def test_a_conditions_draw_does_not_depend_on_its_cell_mates():
    with cell_env("mount", (1, 2)) as alone, cell_env("lighting+mount", (1, 2)) as together:
        cid = alone.model.camera(alone.camera.camera).id
        assert np.array_equal(alone.model.cam_pos[cid], together.model.cam_pos[cid])


@pytest.mark.parametrize("task", ["drawer_open", "pick_place"])
def test_the_fixture_moves_within_3_cm_and_3_degrees_and_the_robot_stays(task):
    with StretchEnv(task, seed=0, rgb_size=SIZE, render=False) as ref:
        bodies = {b: ref.data.xpos[ref.model.body(b).id].copy() for b in ref.task.fixture_bodies}
        base = ref.base_pose.copy()
    moved = 0
    for draw in range(6):
        with cell_env("fixture_moved", (0, draw), task) as env:
            env.reset(0)
            assert np.allclose(env.base_pose, base)
            first = env.task.fixture_bodies[0]
            r = env.data.xmat[env.model.body(first).id].reshape(3, 3)
            yaw = np.rad2deg(abs(pose.matrix_to_rotvec(r @ env.task.fixture_rotation().T)[2]))
            assert yaw <= 3.0 + 1e-6
            for b, p in bodies.items():  # every part of the fixture moves together (the block with its table)
                d = env.data.xpos[env.model.body(b).id] - p
                reach = np.linalg.norm(p[:2] - env.task.origin[:2])
                assert np.abs(d[:2]).max() <= 0.03 + np.deg2rad(3.0) * reach + 1e-3, (b, d)
            moved += np.linalg.norm(env.data.xpos[env.model.body(first).id] - bodies[first]) > 0.002
    assert moved >= 5


def test_the_mount_is_off_by_at_most_2_mm_and_1_degree(nominal):
    with StretchEnv("drawer_open", seed=0, rgb_size=SIZE, render=False) as ref:
        cid = ref.model.camera("robot/iphone").id
        pos0, quat0 = ref.model.cam_pos[cid].copy(), ref.model.cam_quat[cid].copy()
    for draw in range(5):
        with cell_env("mount", (0, draw)) as env:
            pos, quat = env.model.cam_pos[cid], env.model.cam_quat[cid]
            assert 0 < np.linalg.norm(pos - pos0) <= 0.002 + 1e-9
            angle = 2 * np.rad2deg(np.arccos(min(1.0, abs(float(np.dot(quat, quat0))))))
            assert 0 < angle <= 1.0 + 1e-6


def test_start_noise_moves_the_start_within_its_range(nominal):
    w0 = nominal["wrist"]
    with cell_env("start_noise") as env:
        w = env.wrist
    diffs = np.array([w.base_x - w0.base_x, w.lift - w0.lift, w.arm - w0.arm])
    angles = np.array([w.wrist_yaw - w0.wrist_yaw, w.wrist_pitch - w0.wrist_pitch, w.wrist_roll - w0.wrist_roll])
    assert 0 < np.abs(diffs).max() <= 0.03 and 0 < np.abs(angles).max() <= np.deg2rad(4.0)


def test_distractors_stand_on_the_surface_by_the_fixture():
    for draw in range(4):
        with cell_env("distractors", (0, draw)) as env:
            env.reset(0)
            mujoco.mj_step(env.model, env.data, nstep=300)  # half a second: they have settled
            names = [env.model.body(i).name for i in range(env.model.nbody)]
            objects = [n for n in names if n.startswith("distractor_")]
            assert 1 <= len(objects) <= 3
            ((centre, half),) = env.task.surfaces()
            for n in objects:
                local = env.task.fixture_rotation().T @ (env.data.xpos[env.model.body(n).id] - env.task.origin)
                assert np.all(np.abs(local[:2] - centre[:2]) <= half + 1e-3), (n, local)
                assert centre[2] < local[2] < centre[2] + 0.12, (n, local)  # resting on the top, not fallen


def test_camera_and_depth_conditions_change_frames_as_stated(nominal):
    with cell_env("camera") as env:
        rgb, depth = frame(env)
    assert np.array_equal(depth, nominal["depth"]) and np.abs(rgb - nominal["rgb"]).mean() > 2
    with cell_env("depth_reflective") as env:
        rgb, depth = frame(env)
    extra = depth - nominal["depth"]
    assert np.array_equal(rgb, nominal["rgb"])
    assert 0.3 - 1e-4 <= extra[96, 128] <= 1.0 + 1e-4 and extra[0, 0] == 0  # the middle reads too far, not the rim
    with cell_env("depth_lidar") as env:
        _, depth = frame(env)
    ok = np.isfinite(depth)
    assert not np.array_equal(depth[ok], nominal["depth"][ok])


def test_colour_temperature_is_neutral_at_daylight_and_warm_below():
    assert kelvin_rgb(6500) == pytest.approx([1, 1, 1])
    r, g, b = kelvin_rgb(2700)
    assert r == pytest.approx(1.0, abs=0.05) and r > g > b and b < 0.6
