"""What the simulated phone shows, on every path a frame takes to the policy: the grabber's tips come up from
the bottom centre of the image, as in the original's HoNY frames and photos (the phone lies in landscape,
lens on its lower edge: shared/reference/real-world-notes.md).

The fingers are found without trusting any frame convention: the same scene is rendered twice, fingers
shown and fingers made invisible (physics untouched), and both go through the whole path (the sim Stick's
``.r3d`` of each app version -> ``stick-data convert`` -> H.264; the simulated robot's USB-portrait frames ->
the record3d camera's turn). The pixels that differ are the fingers'."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robot_server.cameras.sim import SimCamera
from sim import tasks
from sim.robot_env import PREFIX, StretchEnv
from sim.stick import SIDES, StickSim
from sim.tasks import Segment
from stick_data.convert import ConvertOptions, convert_batch
from stick_data.trajectory import Trajectory
from stick_data.video import read_video

SIZE = (160, 120)


def finger_geoms(model: mujoco.MjModel, finger_bodies: list[str]) -> np.ndarray:
    roots = {model.body(name).id for name in finger_bodies}
    inside = [g for g in range(model.ngeom) if _under(model, int(model.geom_bodyid[g]), roots)]
    assert inside, finger_bodies
    return np.array(inside)


def _under(model: mujoco.MjModel, body: int, roots: set[int]) -> bool:
    while body > 0:
        if body in roots:
            return True
        body = int(model.body_parentid[body])
    return False


def assert_tips_come_up_from_the_bottom_centre(shown: np.ndarray, hidden: np.ndarray) -> None:
    diff = np.abs(shown.astype(np.int16) - hidden.astype(np.int16)).max(axis=2) > 16  # H.264 noise is below
    rows, cols = np.nonzero(diff)
    h, w = diff.shape
    assert len(rows) > 0.02 * h * w, "no fingers in view"
    assert rows.max() >= h - 2, "the fingers do not reach the bottom edge"
    assert np.median(rows) > 0.6 * h, "the fingers sit high in the image"
    span = np.percentile(cols, [2, 98])
    assert abs(span.mean() - (w - 1) / 2) < 0.08 * w, f"the fingers are off centre (columns {span} of {w})"
    bottom = cols[rows >= h - 3]
    assert bottom.min() < w / 2 < bottom.max(), "both fingers should enter, one each side of the centre"


def record_still(stick: StickSim, start: np.ndarray, out, orientation: str) -> None:
    still = [Segment(pose=start, gripper=1.0, duration=0.2)]
    stick.play(still, start, out=out, orientation=orientation, keep_failures=True)


@pytest.mark.parametrize("orientation", ["landscape", "portrait"])
def test_converted_stick_demos_of_each_app_version_show_the_tips_at_the_bottom_centre(orientation, tmp_path):
    task = tasks.make("drawer_open", seed=0)
    start = task.stick_starts()[12]
    paths = []
    for shown in (True, False):
        stick = StickSim(task, start, rgb_size=SIZE)
        if not shown:
            stick.model.geom_rgba[finger_geoms(stick.model, [f"finger_{s}" for s in SIDES]), 3] = 0.0
        paths.append(tmp_path / f"{orientation}_{'shown' if shown else 'hidden'}.r3d")
        record_still(stick, start, paths[-1], orientation)
        stick.close()
    results = convert_batch(paths, ConvertOptions(out=tmp_path / "data", task="T", home="H", env="E",
                                                  gripper_from_metadata=True), workers=1, progress=False)  # fmt: skip
    assert all(r.status == "converted" for r in results), results
    frames = [read_video(Trajectory(r.output).video_path())[0] for r in results]
    assert_tips_come_up_from_the_bottom_centre(*frames)


def test_the_simulated_robots_camera_shows_the_tips_at_the_bottom_centre():
    env = StretchEnv("drawer_open", seed=0, rgb_size=SIZE)
    try:
        env.reset(3)
        camera = SimCamera(env)
        shown = camera.read(1.0).rgb
        fingers = [PREFIX + f"link_gripper_finger_{s}" for s in SIDES]
        env.model.geom_rgba[finger_geoms(env.model, fingers), 3] = 0.0
        hidden = camera.read(1.0).rgb
    finally:
        env.close()
    assert shown.shape == (SIZE[1], SIZE[0], 3)  # turned back to landscape from the USB stream's portrait
    assert_tips_come_up_from_the_bottom_centre(shown, hidden)
