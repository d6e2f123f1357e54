"""``stick-data view`` draws a simulated demo: the contact sheet shows the frames it says it shows, the
path and action pictures are written, and ``--rerun`` writes a recording Rerun itself verifies."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from stick_data_sim import ENV, HOME, TASK

from stick_data import cli, view
from stick_data.trajectory import Trajectory
from stick_data.video import read_video


@pytest.fixture(scope="module")
def folder(sim_dataset) -> Path:
    return sim_dataset / TASK / HOME / ENV / "drawer_open_000"


def test_view_writes_the_three_pictures(folder, tmp_path, capsys):
    assert cli.main(["view", str(folder), "--out", str(tmp_path), "--every", "20"]) == 0
    written = [Path(p) for p in capsys.readouterr().out.split()]
    assert [p.name for p in written] == ["drawer_open_000_sheet.png", "drawer_open_000_path.png",
                                         "drawer_open_000_actions.png"]  # fmt: skip
    images = {p.name: cv2.imread(str(p)) for p in written}
    assert all(im is not None and im.shape[0] > 300 and im.shape[1] > 600 for im in images.values())
    # 118 frames, every 20th: 6 frames, one row of RGB over depth; every 10th makes two rows
    one_row = images["drawer_open_000_sheet.png"].shape[0]
    view.contact_sheet(view.Demo.load(folder), tmp_path / "ten.png", every=10)
    assert cv2.imread(str(tmp_path / "ten.png")).shape[0] > 1.8 * one_row


def test_contact_sheet_shows_the_frames_it_names(folder, tmp_path):
    """The sheet's first cell holds frame 0 and its last cell frame 100 (every 20th of 118): find each
    sim frame in the sheet by template matching and check where it lands."""
    demo = view.Demo.load(folder)
    path = view.contact_sheet(demo, tmp_path / "sheet.png", every=20)
    sheet = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    frames = read_video(Trajectory(folder).video_path())
    cells = []
    for i in (0, 100):
        scale = 0.4  # the sheet draws a 256x256 frame at roughly 100x100 pixels; the template is matched near that
        best = max(((cv2.minMaxLoc(cv2.matchTemplate(sheet, cv2.resize(frames[i], None, fx=s, fy=s), cv2.TM_CCOEFF_NORMED)), s)
                    for s in np.linspace(scale - 0.1, scale + 0.2, 13)), key=lambda r: r[0][1])  # fmt: skip
        (_, score, _, where), _ = best
        assert score > 0.8, (i, score)
        cells.append(where[0])
    assert (
        cells[0] < sheet.shape[1] / 6 < 5 * sheet.shape[1] / 6 < cells[1] + sheet.shape[1] / 6
    )  # first and last column


def test_depth_colours_mark_invalid_pixels_black_and_near_warm():
    d = np.array([[0.15, 1.9, np.nan, 0.0]], np.float32)
    rgb = view.depth_colours(d)
    assert (rgb[0, 2] == 0).all() and (rgb[0, 3] == 0).all()
    assert rgb[0, 0, 0] > 4 * rgb[0, 0, 2] and rgb[0, 1, 2] > 2 * rgb[0, 1, 0]  # near: red; far: blue


def test_view_refuses_what_is_not_a_trajectory(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "not a trajectory folder" in capsys.readouterr().err


def test_rerun_recording_verifies_and_holds_every_stream(folder, tmp_path):
    pytest.importorskip("rerun")
    rrd = tmp_path / "demo.rrd"
    assert cli.main(["view", str(folder), "--out", str(tmp_path), "--rerun", str(rrd)]) == 0
    assert rrd.read_bytes()[:4] == b"RRF2"  # Rerun's file magic
    rerun = Path(sys.executable).parent / "rerun"  # the CLI the rerun-sdk wheel installs
    verified = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert verified.returncode == 0, verified.stderr
    printed = subprocess.run([str(rerun), "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120).stdout
    for entity in ("/world/camera/rgb", "/world/camera/depth", "/world/camera", "/world/path", "/gripper",
                   "/action/x", "/action/gripper"):  # fmt: skip
        assert entity in printed, entity
