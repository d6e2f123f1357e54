"""The printed parts: watertight meshes of the specified size, every phone in its pocket with the documented
clearance, a clear camera view, the robot mount's geometry putting the camera where each robot model's mount
(``hardware.MOUNTS``) says, and ``hardware build`` writing them and the mount as assembled."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

pytest.importorskip("build123d")

from hardware import mount_for  # noqa: E402
from hardware import parts as hp  # noqa: E402
from hardware.build import to_mesh  # noqa: E402
from hardware.clearance import pixel_rays, view_in_wrist  # noqa: E402
from hardware.design import DEFAULT_DESIGN as D  # noqa: E402
from hardware.design import MOUNT_VARIANTS, interface_in_wrist, phone_box_in_lens, pocket  # noqa: E402
from hardware.phones import PHONES, phone  # noqa: E402
from stick_data.pose import ARKIT_IN_CAMERA_LINK  # noqa: E402

ROBOTS = sorted(MOUNT_VARIANTS)


@cache
def mesh(name: str, phone_name: str = "iPhone 15 Pro", robot: str = D.robot):
    """Part ``name`` tessellated in its placement frame (L or link_wrist_roll), built once per session."""
    return to_mesh(hp.build_part(name, phone(phone_name), MOUNT_VARIANTS[robot]))


def ray_distance(m, origin, direction) -> float:
    """Distance from ``origin`` along ``direction`` to the first hit on ``m`` (inf if none)."""
    hits, _, _ = m.ray.intersects_location([origin], [direction])
    if len(hits) == 0:
        return np.inf
    return float(np.min(np.linalg.norm(hits - origin, axis=1)))


@pytest.mark.parametrize("name", ["phone_clamp_bottom", "phone_clamp_top", "knob", "robot_clamp", "grabber_clamp_top",
                                  "grabber_end", "tip_mould"])  # fmt: skip
def test_parts_are_watertight_single_bodies(name):
    m = mesh(name)
    assert m.is_watertight and m.is_winding_consistent
    assert m.body_count == 1
    assert m.volume > 1000.0  # mm^3: a real part, not a sliver


def test_phone_clamp_outer_dimensions_follow_the_phone():
    for name in ("iPhone 12 Pro", "iPhone 15 Pro"):
        p = phone(name)
        ext = mesh("phone_clamp_bottom", name).extents
        ears = 2 * 12.0  # an ear each side, 12 mm past the wall
        expected = (D.grip_length + D.clearance + D.wall, p.width + 2 * D.clearance + 2 * D.wall + ears,
                    D.plate + p.depth - D.squeeze)  # fmt: skip
        np.testing.assert_allclose(ext, expected, atol=0.02)
    np.testing.assert_allclose(mesh("knob").extents[2], 10.0, atol=0.02)
    assert abs(mesh("knob").extents[:2].max() - 26.0) < 0.3


@pytest.mark.parametrize("name", list(PHONES))
def test_phone_fits_its_pocket_with_the_documented_clearance(name):
    p, m = phone(name), mesh("phone_clamp_bottom", name)
    (x0, x1), (y0, y1), (z0, z1) = phone_box_in_lens(p)
    # No part of the phone's body is inside the clamp (sample its faces 0.05 mm inward).
    rng = np.random.default_rng(0)
    pts = rng.uniform([x0, y0, z0], [min(x1, x0 + D.grip_length), y1, z1], size=(4000, 3))
    faces = rng.integers(0, 6, len(pts))
    for axis, (lo, hi) in enumerate(((x0, x1), (y0, y1), (z0, z1))):
        pts[faces == 2 * axis, axis] = lo + 0.05
        pts[faces == 2 * axis + 1, axis] = min(hi, lo + D.grip_length) - 0.05
    assert not m.contains(pts).any()
    # The gaps to the walls and the top stop are the documented clearance, measured on the mesh.
    z = p.depth / 2
    clear_x = next(x for x in np.arange(x0 + 10, x0 + D.grip_length - 15, 1.0)
                   if all(abs(x + p.lens_from_top - b.from_top) > b.length / 2 + D.button_margin + 1 for b in p.buttons))  # fmt: skip
    assert ray_distance(m, [x0 + 0.001, (y0 + y1) / 2, z], [-1, 0, 0]) == pytest.approx(D.clearance, abs=0.01)
    assert ray_distance(m, [clear_x, y1 - 0.001, z], [0, 1, 0]) == pytest.approx(D.clearance, abs=0.01)
    assert ray_distance(m, [clear_x, y0 + 0.001, z], [0, -1, 0]) == pytest.approx(D.clearance, abs=0.01)
    # The back rests on the plate; the walls stop short of the screen so the cover presses the phone.
    assert ray_distance(m, [x0 + 60, (y0 + y1) / 2, 0.001], [0, 0, -1]) == pytest.approx(0.0, abs=0.01)
    wall_top = m.bounds[1][2]
    assert wall_top == pytest.approx(p.depth - D.squeeze, abs=0.01)


@pytest.mark.parametrize("name", ["iPhone 13 Pro", "iPhone 16 Pro", "iPhone 17 Pro"])
def test_buttons_are_not_pressed_by_the_walls(name):
    p, m = phone(name), mesh("phone_clamp_bottom", name)
    (_, _), (y0, y1), _ = phone_box_in_lens(p)
    for b in p.buttons:
        x = b.from_top - p.lens_from_top
        if x + b.length / 2 > pocket(p).x[1]:
            continue  # below the clamp
        y, direction = (y1, [0, 1, 0]) if b.edge == "lens" else (y0, [0, -1, 0])
        for dx in (-b.length / 2, 0.0, b.length / 2):
            assert ray_distance(m, [x + dx, y, p.depth / 2], direction) == np.inf, (b.name, dx)


def _camera_rays(half_fov_x_deg=33.5, half_fov_y_deg=26.0, n=9) -> np.ndarray:
    """Directions (camera frame) over the main camera's 4:3 field of view, edges included."""
    ax, ay = np.tan(np.radians(half_fov_x_deg)), np.tan(np.radians(half_fov_y_deg))
    u, v = np.meshgrid(np.linspace(-ax, ax, n), np.linspace(-ay, ay, n))
    d = np.stack([u.ravel(), v.ravel(), -np.ones(u.size)], axis=1)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("name", ["iPhone 12 Pro", "iPhone 15 Pro", "iPhone 17 Pro"])
def test_clamp_leaves_the_camera_and_lidar_a_clear_view(name):
    p = phone(name)
    m = mesh("phone_clamp_bottom", name)
    cam_in_l = np.array([0.0, 0.0, -D.lens_standoff])
    for d in _camera_rays():
        assert ray_distance(m, cam_in_l, d) == np.inf
    lidar = np.array([p.lidar_from_top - p.lens_from_top, p.lens_from_side - p.lidar_from_side, -0.5])
    assert ray_distance(m, lidar, [0, 0, -1]) == np.inf


@pytest.mark.parametrize("robot", ROBOTS)
def test_no_clamp_is_in_the_cameras_view(robot):
    """The robot clamp's and the grabber clamp's risers reach the phone beside its camera, out of the 67 x 52 degree
    landscape view (rays through every pixel centre of a 64 x 48 image and along its four edges)."""
    n = view_in_wrist(MOUNT_VARIANTS[robot])
    rays = pixel_rays(64, 48)
    edges = np.vstack([rays[0], rays[-1], rays[:, 0], rays[:, -1], pixel_rays(2, 2).reshape(-1, 3)])
    dirs = np.vstack([rays.reshape(-1, 3), edges]) @ n[:3, :3].T
    origins = np.broadcast_to(n[:3, 3], dirs.shape)
    for name in ("robot_clamp", "robot_clamp_insert", "grabber_clamp_top", "grabber_clamp_bottom"):
        m = mesh(name, robot=robot)
        assert not m.ray.intersects_any(origins, dirs).any(), name


def _plane_vertices_circle_centre(m, plane_point, normal, centre, radius) -> np.ndarray:
    """Centre of the circle of mesh vertices of ``radius`` around ``centre`` on a plane: a hole's measured axis."""
    v = m.vertices
    on_plane = np.abs((v - plane_point) @ normal) < 0.01
    r = np.linalg.norm(np.cross(v - centre, normal), axis=1)
    ring = v[on_plane & (np.abs(r - radius) < 0.05)]
    assert len(ring) >= 8
    return ring.mean(axis=0)


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """4x4 T with T @ a ~ b (rows are points)."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    s = np.diag([1, 1, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ s @ u.T
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, cb - r @ ca
    return t


@pytest.mark.parametrize(("robot", "name"), [("stretch3", "iPhone 13 Pro"), ("stretch3", "iPhone 16 Pro Max"),
                                             ("stretch2", "iPhone 15 Pro")])  # fmt: skip
def test_robot_mount_geometry_puts_the_camera_where_the_mount_says(robot, name):
    """Measured on the meshes alone: the robot clamp's four M3 bores fix the phone clamp; its pocket's floor, top
    stop and lens-edge wall fix the phone; the phone's lens offsets (table) fix the camera."""
    p, d, mount = phone(name), MOUNT_VARIANTS[robot], mount_for(robot)
    clamp, rc = mesh("phone_clamp_bottom", name, robot), mesh("robot_clamp", robot=robot)
    # 1. the M3 holes on the phone clamp's outer face (L frame), and the robot clamp's bores (wrist frame)
    z_face = np.array([0.0, 0.0, -d.plate])
    holes_l = np.array([_plane_vertices_circle_centre(clamp, z_face, np.array([0, 0, 1.0]), np.array([x, y, -d.plate]),
                                                      hp.M3_CLEAR / 2) for x, y in hp.interface_hole_points(d)])  # fmt: skip
    nominal_i = interface_in_wrist(d)  # only a guess of where to look for the bores
    bores_w = []
    for x, y in hp.interface_hole_points(d):
        guess = nominal_i @ np.array([x - d.interface_at[0], y - d.interface_at[1], 0.0, 1.0])
        bores_w.append(_plane_vertices_circle_centre(rc, guess[:3], nominal_i[:3, 2], guess[:3], hp.M3_INSERT_BORE / 2))
    t_w_l = _kabsch(holes_l, np.array(bores_w))
    # 2. the pocket's datum faces, by rays from inside the pocket (L frame)
    (x0, _), (_, y1), _ = phone_box_in_lens(p)
    floor = [np.array([x0 + 50 + dx, -20 + dy, 1.0]) for dx, dy in ((0, 0), (10, 0), (0, 10))]
    floor = np.array([f + ray_distance(clamp, f, [0, 0, -1]) * np.array([0, 0, -1]) for f in floor])
    stop = np.array([0.0, -20.0, 2.0])
    stop = stop + ray_distance(clamp, stop, [-1, 0, 0]) * np.array([-1, 0, 0])
    side_x = next(x for x in np.arange(x0 + 20, x0 + 85, 1.0)
                  if all(abs(x + p.lens_from_top - b.from_top) > b.length / 2 + d.button_margin + 1 for b in p.buttons))  # fmt: skip
    side = np.array([side_x, 0.0, 2.0])
    side = side + ray_distance(clamp, side, [0, 1, 0]) * np.array([0, 1, 0])
    normal = np.cross(floor[1] - floor[0], floor[2] - floor[0])
    normal /= np.linalg.norm(normal) * np.sign(normal[2])
    # the phone rests on the floor, centred between the walls and the clearance off the top stop
    lens_l = np.array([stop[0] + d.clearance + p.lens_from_top, side[1] - d.clearance - p.lens_from_side, floor[0][2]])
    camera_l = lens_l - d.lens_standoff * normal
    camera_w = (t_w_l @ np.append(camera_l, 1.0))[:3] / 1000.0
    np.testing.assert_allclose(camera_w, mount.xyz, atol=0.0005)
    # orientation: the floor's normal and the stop's direction give ARKit's frame C, the camera link S turned
    axes_l = np.column_stack([[1.0, 0, 0], np.cross(normal, [1.0, 0, 0]), normal])
    r_w = t_w_l[:3, :3] @ axes_l
    expected = mount.rotation() @ ARKIT_IN_CAMERA_LINK
    angle = np.degrees(np.arccos(np.clip((np.trace(r_w.T @ expected) - 1) / 2, -1, 1)))
    assert angle < 0.1
    # landscape: the phone's long side (C's x) runs along link_wrist_roll's -x, its lens edge (C's y) points down
    np.testing.assert_allclose(r_w[:, 0], [-1.0, 0.0, 0.0], atol=1e-3)
    assert r_w[1, 1] > 0.85


def test_every_listed_phone_builds_a_valid_clamp():
    for name in PHONES:
        for part in ("phone_clamp_bottom", "phone_clamp_top"):
            solid = hp.build_part(part, phone(name), D)
            assert solid.is_valid and len(solid.solids()) == 1, (name, part)


def test_hardware_build_writes_stl_step_and_previews(tmp_path, capsys):
    import trimesh

    from hardware.cli import main

    out = tmp_path / "parts"
    assert main(["build", "--phone", "iPhone 16 Pro", "--out", str(out), "--part", "phone_clamp_top", "--part",
                 "robot_clamp_insert_pad"]) == 0  # fmt: skip
    for name in ("phone_clamp_top", "robot_clamp_insert_pad"):
        stl = trimesh.load(out / f"{name}.stl")
        assert stl.is_watertight and stl.bounds[0][2] == pytest.approx(0.0, abs=1e-6)  # on the bed
        assert (out / f"{name}.step").read_text().startswith("ISO-10303-21")
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(sorted(trimesh.load(out / "robot_clamp_insert_pad.stl").extents),
                               sorted((D.gripper_section[0], D.pad, D.collar_z[1] - D.collar_z[0] - 2.0)), atol=0.01)  # fmt: skip
    assert (out / "assembly_robot.png").exists() and (out / "assembly_stick.png").exists()
    assert not (out / "assembly_robot.stl").exists()  # only a build with every robot-side part has the assembly
    assert f"iPhone 16 Pro on {D.robot}: 2 parts" in capsys.readouterr().out


def test_hardware_build_writes_the_robot_mount_as_assembled(tmp_path, capsys):
    """``assembly_robot.stl``: every printed robot-side part and the phone, separate closed bodies where they sit
    in link_wrist_roll (mm)."""
    import trimesh

    from hardware.build import phone_mesh
    from hardware.cli import main
    from hardware.design import lens_in_wrist

    p, d = phone("iPhone 15 Pro"), MOUNT_VARIANTS["stretch2"]
    out = tmp_path / "s2"
    robot_side = [a for name in hp.ASSEMBLIES["robot"] for a in ("--part", name)]
    assert main(["build", "--robot", "stretch2", "--phone", p.name, "--out", str(out), "--no-step", "--no-png",
                 *robot_side]) == 0  # fmt: skip
    assert "iPhone 15 Pro on stretch2: 7 parts" in capsys.readouterr().out
    bodies = trimesh.load(out / "assembly_robot.stl").split(only_watertight=False)
    assert len(bodies) == 9 and all(b.is_watertight for b in bodies)  # 6 parts, the knob twice, the phone
    # the same solids as the printed files, the knob twice, and the phone's body where the design puts it
    printed = {n: trimesh.load(out / f"{n}.stl").volume for n in hp.ASSEMBLIES["robot"]}
    phone_box = phone_mesh(p, d)
    expected = [*printed.values(), printed["knob"], phone_box.volume]
    np.testing.assert_allclose(sorted(b.volume for b in bodies), sorted(expected), rtol=1e-6)
    box = next(b for b in bodies if abs(b.volume - phone_box.volume) < 1e-3)
    np.testing.assert_allclose(box.bounds, phone_box.bounds, atol=1e-3)
    # the knobs stand on the cover's ears, above the screen (L's z), either side of the pocket
    to_lens = np.linalg.inv(lens_in_wrist(d))
    knobs = [b.copy().apply_transform(to_lens) for b in bodies if abs(b.volume - printed["knob"]) < 1e-3]
    assert len(knobs) == 2
    for k in knobs:
        assert k.bounds[0][2] == pytest.approx(p.depth + d.cover + 2.0, abs=1e-3)
    assert sorted(k.centroid[1] < 0 for k in knobs) == [False, True]


def test_hardware_build_refuses_an_unknown_phone(tmp_path, capsys):
    from hardware.cli import main

    assert main(["build", "--phone", "iPhone 11 Pro", "--out", str(tmp_path / "p")]) == 2
    assert "unknown phone 'iPhone 11 Pro'; known: iPhone 12 Pro" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
    (tmp_path / "file").write_text("")
    assert main(["build", "--out", str(tmp_path / "file"), "--part", "knob", "--no-step", "--no-png"]) == 2
    assert capsys.readouterr().err.startswith("hardware build: [Errno 17] File exists")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["iPhone 13 Pro", "iPhone 15 Pro", "iPhone 17 Pro Max"])
def test_full_build_for_three_phones(tmp_path, name):
    import trimesh

    from hardware.cli import main
    from hardware.parts import PARTS

    assert main(["build", "--phone", name, "--out", str(tmp_path)]) == 0
    for part in PARTS:
        assert trimesh.load(tmp_path / f"{part}.stl").is_watertight, part
        assert (tmp_path / f"{part}.step").stat().st_size > 1000


@pytest.mark.parametrize(
    ("name", "min_area"),
    [("phone_clamp_bottom", 4000.0), ("phone_clamp_top", 1000.0), ("robot_clamp", 2000.0),
     ("grabber_clamp_top", 1000.0), ("knob", 400.0), ("tip_mould", 1000.0), ("robot_clamp_pad", 250.0)],
)  # fmt: skip
def test_parts_lie_on_a_flat_print_face(name, min_area):
    """mm^2 of face on the bed: the phone clamp on its back plate, the clamps on the collar's end face that their
    riser ends flush with."""
    printed = to_mesh(hp.for_printing(name, hp.build_part(name, phone("iPhone 15 Pro"), D)))
    assert printed.bounds[0][2] == pytest.approx(0.0, abs=1e-6)
    on_bed = (np.abs(printed.triangles_center[:, 2]) < 1e-3) & (printed.face_normals[:, 2] < -0.999)
    assert printed.area_faces[on_bed].sum() > min_area
