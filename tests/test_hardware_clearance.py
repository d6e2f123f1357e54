"""The robot mount against Hello Robot's own meshes, for each robot model's variant, fingers open and closed: no
printed part nor the phone overlaps a link, each clears every link by 2 mm except the gripper body the collar
grips, the camera sees both fingertips past every other link (each under 1 % of the image, the D405 nowhere), and
the stretch3 pose shows the fingertips where the original pose shows the Stretch 2's, at the same size."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

pytest.importorskip("build123d")
trimesh = pytest.importorskip("trimesh")

from hardware import clearance as hc  # noqa: E402
from hardware.design import MOUNT_VARIANTS, camera_link_in_wrist  # noqa: E402
from hardware.mount_check import CLAMPING_PARTS, D405, mount_report  # noqa: E402
from hardware.phones import phone  # noqa: E402

ROBOTS = sorted(MOUNT_VARIANTS)
OPENINGS = ("open", "closed")
PHONE = "iPhone 13 Pro"  # the default phone, and the simulator's


@cache
def report(robot: str):
    return mount_report(robot, phone(PHONE))


# ---------------------------------------------------------------- the measuring tools on known geometry


def _box(centre, size=(10.0, 10.0, 10.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=size).apply_translation(centre)


def test_clearance_measures_gaps_overlaps_and_containment():
    part = hc.Surface.of(_box((0.0, 0.0, 0.0)))
    assert hc.clearance(part, hc.Surface.of(_box((13.0, 0.0, 0.0)))) == pytest.approx(3.0, abs=0.01)
    assert hc.clearance(part, hc.Surface.of(_box((9.0, 2.0, 0.0)))) == pytest.approx(-1.0, abs=0.05)
    assert hc.clearance(part, hc.Surface.of(_box((40.0, 0.0, 0.0)))) == np.inf
    # a link mesh with a hole (not watertight, as some of Hello Robot's are) around the part: the part is inside it
    shell = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    shell.update_faces(np.arange(len(shell.faces)) != 0)
    assert not shell.is_watertight
    assert hc.clearance(part, hc.Surface.of(shell)) == -np.inf
    assert hc.clearance(part, hc.Surface.of(shell.copy().apply_translation((60.0, 0.0, 0.0))), within=60.0) > 0


def test_camera_view_is_upright_landscape_with_the_67_degree_field_across():
    d = MOUNT_VARIANTS["stretch3"]
    n = hc.view_in_wrist(d)
    ahead = n[:3, 3] - 200.0 * n[:3, 2]
    right, up = n[:3, 0], n[:3, 1]
    # image right is link_wrist_roll's x, image up leans away from the fingers (-y), as in the original frames
    np.testing.assert_allclose(right, [1.0, 0.0, 0.0], atol=1e-12)
    assert up[1] < -0.8
    tx = np.tan(np.radians(33.5))
    markers = {
        "centre": ahead,
        "right_edge": ahead + 200.0 * tx * 0.95 * right,
        "top": ahead + 200.0 * tx * 0.75 * 0.9 * up,
    }
    view = hc.camera_view(
        d, {k: trimesh.creation.icosphere(radius=5.0).apply_translation(p) for k, p in markers.items()}
    )
    rows, cols = view.labels.shape
    assert (rows, cols) == (48, 64)
    for k, (want_x, want_y) in {"centre": (0.5, 0.5), "right_edge": (0.975, 0.5), "top": (0.5, 0.05)}.items():
        hit = np.argwhere(view.labels == view.names.index(k))
        assert len(hit), k
        np.testing.assert_allclose(((hit[:, 1].mean() + 0.5) / cols, (hit[:, 0].mean() + 0.5) / rows),
                                   (want_x, want_y), atol=0.03)  # fmt: skip
        np.testing.assert_allclose(hc.project(d, markers[k])[0], (want_x, want_y), atol=1e-9)


# ---------------------------------------------------------------- Hello Robot's meshes


def test_the_links_below_link_wrist_roll_are_hello_robots():
    assert set(hc.robot_links("stretch2", "open")) == {
        "link_wrist_roll", "link_straight_gripper", "link_gripper_finger_left", "link_gripper_finger_right",
        "link_gripper_fingertip_left", "link_gripper_fingertip_right",
    }  # fmt: skip
    sg3 = hc.robot_links("stretch3", "open")
    assert {"link_gripper_s3_body", D405, "link_aruco_d405", "link_aruco_fingertip_left"} <= set(sg3)
    assert len(sg3) == 10
    d405 = sg3[D405]  # the camera sits on top of the SG3 body (-y), between its wrist end and the finger pivots
    assert d405.bounds[1][1] < -40.0 and 50.0 < d405.centroid[2] < 80.0
    # the fingertips are the same mesh on both grippers
    tips = [hc.robot_links(r, "open")["link_gripper_fingertip_left"] for r in ROBOTS]
    assert tips[0].area == pytest.approx(tips[1].area, rel=1e-6)


@pytest.mark.parametrize("robot", ROBOTS)
def test_fingers_open_and_closed(robot):
    """Closed: the pads meet (under a millimetre apart, never through each other); open: 90 mm or more apart."""
    gaps = {}
    for opening in OPENINGS:
        links = hc.robot_links(robot, opening)
        left, right = (hc.Surface.of(links[n]) for n in hc.FINGERTIP_LINKS)
        gaps[opening] = hc.clearance(left, right, within=200.0)
    assert 0.0 <= gaps["closed"] < 1.0
    assert gaps["open"] >= 90.0


# ---------------------------------------------------------------- the mount on the robot


@pytest.mark.parametrize("opening", OPENINGS)
@pytest.mark.parametrize("robot", ROBOTS)
def test_the_mount_touches_only_the_gripper_body_it_clamps(robot, opening):
    r = report(robot)
    gaps = r.openings[opening].gaps
    assert {part for part, _ in gaps} >= {"phone", "phone_clamp_bottom", "phone_clamp_top", "knob_1", "knob_2",
                                          *CLAMPING_PARTS}  # fmt: skip
    for (part, link), gap in gaps.items():
        if r.may_touch(part, link):
            assert gap >= -0.01, (part, link, gap)
        else:
            assert gap >= 2.0, (part, link, gap)
    # the collar grips: its pads bear on the body on its top, sides and underside
    for pad in ("robot_clamp_pad", "robot_clamp_insert_pad"):
        assert gaps[(pad, r.clamped_link)] < 0.5, pad
    assert r.failures() == []


@pytest.mark.parametrize("opening", OPENINGS)
@pytest.mark.parametrize("robot", ROBOTS)
def test_the_camera_sees_every_fingertip_past_the_robot(robot, opening):
    r = report(robot)
    coverage = r.openings[opening].coverage
    for tip in hc.FINGERTIP_LINKS:
        assert coverage[tip] > 0.005, tip  # a tip is ~1 % of the image; no link hides it
    links = set(hc.robot_links(robot, opening))
    for name, share in coverage.items():
        if name not in links:
            assert share == 0.0, name  # nothing of the mount or the phone is in view
        elif not hc.is_seen_link(name):
            assert share <= 0.01, name
    assert coverage.get(D405, 0.0) == 0.0


def test_the_d405_stays_out_of_a_fine_image_too():
    d = MOUNT_VARIANTS["stretch3"]
    links = hc.robot_links("stretch3", "open")
    coverage = hc.camera_view(d, links, 256, 192).coverage()
    assert coverage[D405] == 0.0 and coverage["link_gripper_s3_body"] == 0.0 and coverage["link_aruco_d405"] == 0.0
    # the original pose on the SG3: the D405's hood (part of the SG3 body) and its marker hide ~77 % of the image,
    # which is why stretch3 has a pose of its own
    original = replace(d, lens_on_wrist=MOUNT_VARIANTS["stretch2"].lens_on_wrist, tilt_deg=15.0)
    hidden = hc.camera_view(original, links).coverage()
    assert hidden["link_gripper_s3_body"] + hidden["link_aruco_d405"] > 0.75


@pytest.mark.parametrize("opening", OPENINGS)
def test_stretch3_shows_the_fingertips_where_the_original_does(opening):
    offset, size = report("stretch3").tip_errors(opening)
    assert np.abs(offset).max() < 0.02  # fraction of the image
    assert abs(size) < 0.02
    same_offset, same_size = report("stretch2").tip_errors(opening)
    assert np.abs(same_offset).max() < 1e-12 and abs(same_size) < 1e-12  # the original is its own reference
    lens = camera_link_in_wrist(MOUNT_VARIANTS["stretch3"])[:3, 3]
    np.testing.assert_allclose(lens, MOUNT_VARIANTS["stretch3"].lens_on_wrist)


def test_hardware_check_prints_the_table_and_passes(capsys):
    from hardware.cli import main

    assert main(["check", "--robot", "stretch3", "--phone", PHONE]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1] == "PASS"
    assert "gripper_camera_link" in out and "grasp point" in out
