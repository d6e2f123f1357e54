"""'Another day in the same home' (sim.conditions): each condition changes what it names, within its stated
range, drawn from the episode's seed; at severity 0 the scene is the nominal one; the nominal scene is the
one the demonstrations were recorded in."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import sim  # noqa: F401  (first: MuJoCo's GL backend)
from sim import conditions
from sim.conditions import Lighting, episode_env, parse, parse_cell
from sim.light_colour import LAMP_K, kelvin_rgb, lamp_tint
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
    assert np.isfinite(kelvin_rgb(1000)).all()
    with pytest.raises(ValueError, match="colour temperature 500 K is outside 1000-40000 K"):
        kelvin_rgb(500)


@pytest.mark.parametrize("name", conditions.names())
def test_every_condition_takes_severities_up_to_its_limit_and_refuses_more(name):
    cls = conditions._REGISTRY[name]
    assert cls.MAX_SEVERITY >= 1.0 and conditions.make(name, cls.MAX_SEVERITY).severity == cls.MAX_SEVERITY
    above = cls.MAX_SEVERITY + 0.01
    with pytest.raises(ValueError, match=rf"condition {name}: severity {above:g} is outside its allowed range "
                                         rf"0\.\.{cls.MAX_SEVERITY:g} \(.+\)"):  # fmt: skip
        parse_cell(f"{name}@{above:g}")
    with pytest.raises(ValueError, match=rf"condition {name}: severity -0.5 is outside"):
        conditions.make(name, -0.5)


def test_the_limits_are_where_a_draw_would_leave_the_physical_range():
    assert Lighting.MAX_SEVERITY == 2.3  # 4000 - 1300 * 2.3 = 1010 K, just above the fit's 1000 K
    assert Lighting(Lighting.MAX_SEVERITY).lamp_kelvin_range()[0] >= conditions.KELVIN_FIT[0]
    assert conditions.CameraShift.MAX_SEVERITY * conditions.CameraShift.WHITE_BALANCE <= 1.0
    assert conditions.MountOffset.MAX_SEVERITY * conditions.MountOffset.METRES <= 0.003  # the clamp's 3 mm lip
    noise = conditions.StartNoise
    assert noise.MAX_SEVERITY * noise.METRES <= conditions.NOMINAL_ARM  # the arm never retracts past 0
    with pytest.raises(ValueError, match=r"condition lighting: severity 2.5 is outside its allowed range 0\.\.2\.3"):
        parse_cell("another_day@2.5")


def lamp_colours(severity: float, draws: int = 400) -> np.ndarray:
    rng = np.random.default_rng(7)
    return np.array([Lighting(severity).lamp_colour(rng) for _ in range(draws)])


def test_lamps_are_drawn_warmer_and_cooler_than_the_nominal_lamp():
    colours = lamp_colours(1.0)
    assert np.isfinite(colours).all() and (colours > 0).all()
    blue_over_red = colours[:, 2] / colours[:, 0]  # the gain cancels: the colour temperature alone
    warmest, coolest = (lamp_tint(k)[2] / lamp_tint(k)[0] for k in LAMP_K)
    assert warmest == pytest.approx(0.53, abs=0.01) and coolest == pytest.approx(1.50, abs=0.01)
    assert warmest - 1e-9 <= blue_over_red.min() and blue_over_red.max() <= coolest + 1e-9
    assert (blue_over_red < 0.9).mean() > 0.2 and (blue_over_red > 1.1).mean() > 0.2  # both sides, often
    assert blue_over_red.min() < 0.6 and blue_over_red.max() > 1.4  # out to the ends of 2700-6500 K
    gains = colours[:, 0] / lamp_tint(LAMP_K[0])[0]  # red is 1 in every tint from 2700 K to 6500 K
    assert 1 / 1.6 - 1e-9 <= gains.min() < 0.7 and 1.5 < gains.max() <= 1.6 + 1e-9
    assert np.array_equal(lamp_colours(0.0, 5), np.ones((5, 3)))  # severity 0: the nominal lamp


def test_lamp_colours_stay_finite_up_to_the_largest_severity():
    colours = lamp_colours(Lighting.MAX_SEVERITY)
    assert np.isfinite(colours).all() and (colours[:, :2] > 0).all() and (colours[:, 2] >= 0).all()
    blue_over_red = colours[:, 2] / colours[:, 0]  # below 1900 K the fit gives no blue at all
    assert blue_over_red.min() < 0.2 and blue_over_red.max() > 1.6  # past 2700 K and 6500 K, both ways
    with cell_env(f"lighting@{Lighting.MAX_SEVERITY}") as env:
        m = env.model
        diffuse = np.array([m.light_diffuse[m.light(n).id] for n in ("ceiling", "fill")])
        assert np.isfinite(diffuse).all() and (diffuse >= 0).all() and (diffuse[:, 0] > 0).all()
        assert np.isfinite(np.asarray(m.vis.headlight.ambient)).all() and min(m.vis.headlight.ambient) >= 0


class Extremes:
    """Stands in for a generator: every uniform draw at one end of its range, the ends given in turn."""

    def __init__(self, *ends: int):
        self.ends = list(ends)

    def uniform(self, low, high, size=None):
        picks = [high if self.ends.pop(0) > 0 else low for _ in range(size or 1)]
        return picks[0] if size is None else np.array(picks)


def fixture_touches(env) -> list[str]:
    """What the fixture touches besides the floor: the robot, a wall, the furniture."""
    m, d = env.model, env.data
    fixture = {m.body(b).id for b in env.task.fixture_bodies}

    def root(g: int) -> int:
        b = m.geom_bodyid[g]
        while m.body_parentid[b] != 0:
            b = m.body_parentid[b]
        return b

    touched = []
    for c in d.contact[: d.ncon]:
        for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
            if root(a) in fixture and root(b) not in fixture and m.geom(b).name != "floor":
                touched.append(m.geom(b).name or m.body(root(b)).name)
    return touched


@pytest.mark.parametrize("ends", [(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)])
def test_the_fixture_moved_as_far_as_allowed_touches_neither_the_robot_nor_the_room(ends):
    """The closest scene (pick_place) with the fixture at a corner of its largest move, from every start."""
    condition = conditions.make("fixture_moved", conditions.FixtureDisplaced.MAX_SEVERITY)
    with StretchEnv("pick_place", seed=0, rgb_size=SIZE, render=False) as env:
        condition.apply(env, Extremes(*ends))
        for start in range(10):
            env.reset(start)
            assert fixture_touches(env) == [], (ends, start)
