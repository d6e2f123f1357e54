"""The Stick's and the robot mount's printed parts as build123d solids (millimetres).

Needs the ``[hardware]`` extra (build123d); nothing else in the project imports this module. Each part
is built in the frame that places it (``hardware.design``: the lens frame L for the phone clamp, the
wrist frame for the clamps that hold it) so that the assembly preview and the mount-pose test read the
same solids that are printed; ``PartSpec.print_pose`` turns a part onto its flat face for the slicer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from build123d import (
    Axis,
    Box,
    Cylinder,
    Location,
    Plane,
    Polygon,
    RegularPolygon,
    Solid,
    extrude,
    fillet,
)

from .design import (
    DEFAULT_DESIGN,
    MountDesign,
    frame,
    interface_in_wrist,
    lens_in_wrist,
    phone_box_in_lens,
    pocket,
)
from .phones import Phone

# Fastener holes (mm): clearance for the screw, heat-set insert bores, nut and head pockets.
M3_CLEAR, M3_INSERT_BORE, M3_INSERT_DEPTH, M3_CSK_HEAD = 3.4, 4.1, 6.0, 6.4
M5_CLEAR, M5_INSERT_BORE, M5_INSERT_DEPTH, M5_CSK_HEAD, M5_NUT_AF = 5.5, 6.4, 12.0, 10.4, 8.3


def box(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float]) -> Solid:
    """An axis-aligned box spanning the given ranges."""
    return Location(((x[0] + x[1]) / 2, (y[0] + y[1]) / 2, (z[0] + z[1]) / 2)) * Box(
        x[1] - x[0], y[1] - y[0], z[1] - z[0])  # fmt: skip


def cylinder(radius: float, z: tuple[float, float], x: float = 0.0, y: float = 0.0) -> Solid:
    """A cylinder along z over ``z`` at (x, y)."""
    return Location((x, y, (z[0] + z[1]) / 2)) * Cylinder(radius, z[1] - z[0])


def countersink(x: float, y: float, z_face: float, head: float, clear: float, depth: float, down: bool) -> Solid:
    """A through hole with a 90 degree countersink whose wide end lies on the face at ``z_face``."""
    sign = -1.0 if down else 1.0
    cone = Solid.make_cone(head / 2, clear / 2, (head - clear) / 2, Plane((x, y, z_face), z_dir=(0, 0, sign)))
    hole = Solid.make_cylinder(clear / 2, depth, Plane((x, y, z_face), z_dir=(0, 0, sign)))
    return cone + hole


def located(shape: Solid, t: np.ndarray) -> Solid:
    """``shape`` (built in a frame) moved by the 4x4 ``t`` (that frame's pose, mm)."""
    plane = Plane(origin=tuple(t[:3, 3]), x_dir=tuple(t[:3, 0]), z_dir=tuple(t[:3, 2]))
    return Location(plane) * shape


def _hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2D points: Andrew's monotone chain."""
    pts = sorted(map(tuple, np.round(points, 6)))

    def turn(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(reversed(pts)))


# ---------------------------------------------------------------- phone clamp (in the lens frame L)


def _ears(p: Phone, d: MountDesign) -> list[tuple[float, float]]:
    """(x, y) of the two knob screws in L: either side of the pocket, near the clamp's lower end."""
    pk = pocket(p, d)
    x = pk.x[1] - 9.0
    return [(x, pk.y[0] - d.wall - 6.0), (x, pk.y[1] + d.wall + 6.0)]


def _ear_blocks(p: Phone, d: MountDesign, z: tuple[float, float]) -> Solid:
    pk = pocket(p, d)
    (x, y_far), (_, y_lens) = _ears(p, d)
    far = box((x - 8, x + 8), (y_far - 6.0, pk.y[0] - d.wall + 0.01), z)
    lens = box((x - 8, x + 8), (pk.y[1] + d.wall - 0.01, y_lens + 6.0), z)
    return far + lens


def phone_clamp_bottom(p: Phone, d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """The cradle: back plate with the camera window, side walls with button cut-outs, the top stop the phone's
    top edge rests against, two ears for the knob screws and the M3 interface pattern (countersunk from the
    pocket so the phone lies flat on the screw heads)."""
    pk = pocket(p, d)
    wall_top = p.depth - d.squeeze
    xo = (pk.x[0] - d.wall, pk.x[1])
    yo = (pk.y[0] - d.wall, pk.y[1] + d.wall)
    part = box(xo, yo, (-d.plate, wall_top)) - box((pk.x[0], pk.x[1] + 1), pk.y, (0.0, wall_top + 1))
    part += _ear_blocks(p, d, (-d.plate, wall_top))
    part = fillet(part.edges().filter_by(Axis.Z).group_by(Axis.X)[0], 2.0)  # round the top stop's corners
    part -= _camera_window(p, d)
    for b in p.buttons:
        lo, hi = (
            b.from_top - p.lens_from_top - b.length / 2 - d.button_margin,
            b.from_top - p.lens_from_top + b.length / 2 + d.button_margin,
        )
        if lo < pk.x[1]:
            y = (pk.y[1] - 1, yo[1] + 1) if b.edge == "lens" else (yo[0] - 1, pk.y[0] + 1)
            part -= box((lo, hi), y, (0.8, wall_top + 1))
    for x, y in _ears(p, d):  # M5 countersunk from below: the head sits flush with the plate's outer face
        part -= countersink(x, y, -d.plate, M5_CSK_HEAD, M5_CLEAR, d.plate + wall_top + 1, down=False)
    for x, y in interface_hole_points(d):
        part -= countersink(x, y, 0.0, M3_CSK_HEAD, M3_CLEAR, d.plate + 1, down=True)
    return part


def _camera_window(p: Phone, d: MountDesign) -> Solid:
    """The hole in the back plate the camera bump (lenses, LiDAR, flash) stands through."""
    pk = pocket(p, d)
    top = -p.lens_from_top + p.bump_inset
    edge = p.lens_from_side - p.bump_inset
    x = (max(top - d.window_margin, pk.x[0] + 0.5), top + p.bump_size[0] + d.window_margin)
    y = (max(edge - p.bump_size[1] - d.window_margin, pk.y[0] + 0.5), min(edge + d.window_margin, pk.y[1]))
    return box(x, y, (-d.plate - 1, 0.5))


def interface_hole_points(d: MountDesign) -> list[tuple[float, float]]:
    """The four M3 holes in L (mm)."""
    (u, v), (hu, hv) = d.interface_at, d.interface_holes
    return [(u + su * hu, v + sv * hv) for su in (-1, 1) for sv in (-1, 1)]


def phone_clamp_top(p: Phone, d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """The cover: a frame whose lips press the screen's edges (its underside at the screen, z = depth), pulled
    down by the two knobs onto the phone; the walls stop ``squeeze`` short of it so the phone takes the force."""
    pk = pocket(p, d)
    (x0, _), (y0, y1), _ = phone_box_in_lens(p)
    z = (p.depth, p.depth + d.cover)
    xo = (pk.x[0] - d.wall, pk.x[1])
    yo = (pk.y[0] - d.wall, pk.y[1] + d.wall)
    part = box(xo, yo, z) + _ear_blocks(p, d, (p.depth, p.depth + d.cover + 2.0))
    part -= box((x0 + d.lip, pk.x[1] + 1), (y0 + d.lip, y1 - d.lip), (z[0] - 1, z[1] + 3))
    part = fillet(part.edges().filter_by(Axis.Z).group_by(Axis.X)[0], 2.0)
    for x, y in _ears(p, d):
        part -= cylinder(M5_CLEAR / 2, (z[0] - 1, z[1] + 3), x, y)
    return part


def knob(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """A fluted thumb knob with a captive M5 nut, screwed down on the phone clamp's M5 bolts."""
    radius, height = 13.0, 10.0
    part = cylinder(radius, (0.0, height))
    for k in range(10):
        a = 2 * np.pi * k / 10
        part -= cylinder(2.2, (-1.0, height + 1), radius * np.cos(a) + 0.6 * np.cos(a), radius * np.sin(a))
    part -= cylinder(M5_CLEAR / 2, (-1.0, height + 1))
    nut = RegularPolygon(M5_NUT_AF / np.sqrt(3), 6)  # circumradius of an 8.3 mm across-flats hexagon
    part -= extrude(nut, amount=4.5)
    return fillet(part.edges().group_by(Axis.Z)[-1], 1.0)


# ---------------------------------------------------------------- the clamps that hold the phone (wrist frame)


def _interface_riser(d: MountDesign, seat_x: float, seat_y: tuple[float, float], seat_z: tuple[float, float]) -> Solid:
    """The interface plate (on I) joined to a clamp whose side face lies at x = ``seat_x`` (the strip ``seat_y`` x
    ``seat_z`` of it): the convex hull of the plate's and the strip's profiles across link_wrist_roll's y-z plane,
    extruded along x over the plate's width, and a bridge from there to the clamp's face. The phone lies in
    landscape, so the plate sits beside the camera window, out along the phone's long side; nothing reaches
    behind the phone clamp's outer face (L's z = -plate), so the riser never meets the phone clamp or the camera
    bump. M3 insert bores from I."""
    t = interface_in_wrist(d)
    hu, hv = d.interface_half
    corners = [t @ np.array([0.0, sv * hv, sz, 1.0]) for sv in (-1, 1) for sz in (0.0, -d.interface_thickness)]
    seat = [(y, z) for y in seat_y for z in seat_z]
    hull = _in_front_of_phone_clamp(_hull_2d(np.array([(c[1], c[2]) for c in corners] + seat)), d)
    x_near, x_far = sorted((t[0, 3] - hu, t[0, 3] + hu), key=lambda x: abs(x - seat_x))
    part = _extrude_x(hull, x_near, x_far)
    bridge = _in_front_of_phone_clamp(_hull_2d(np.array(seat)), d)
    part += _extrude_x(bridge, x_near + np.sign(x_near - seat_x) * 0.5, seat_x)  # 0.5 mm into the riser
    for x, y in interface_hole_points(d):
        u, v = x - d.interface_at[0], y - d.interface_at[1]
        bore = Solid.make_cylinder(M3_INSERT_BORE / 2, M3_INSERT_DEPTH + 0.5, Plane((u, v, 0.5), z_dir=(0, 0, -1)))
        part -= located(bore, t)
    return part


def _extrude_x(profile: np.ndarray, x0: float, x1: float) -> Solid:
    """A (y, z) polygon of link_wrist_roll extruded along x between x0 and x1."""
    lo, hi = sorted((x0, x1))
    face = Polygon(*[tuple(q) for q in profile], align=None)
    return extrude(Plane.YZ.offset(lo) * face, amount=hi - lo)


def _in_front_of_phone_clamp(profile: np.ndarray, d: MountDesign) -> np.ndarray:
    """The part of a convex (y, z) polygon of link_wrist_roll in front of the phone clamp's outer face (L's
    z <= -plate: that plane contains link_wrist_roll's x axis direction, so it is a line in y-z)."""
    lens = lens_in_wrist(d)
    normal = lens[1:3, 2]  # L's z in link_wrist_roll's y-z plane
    limit = float(normal @ lens[1:3, 3]) - d.plate
    return _clip_half_plane(profile, normal, limit)


def _clip_half_plane(polygon: np.ndarray, normal: np.ndarray, limit: float) -> np.ndarray:
    """The convex polygon's part where ``normal . p <= limit`` (one Sutherland-Hodgman pass)."""
    out = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        da, db = normal @ a - limit, normal @ b - limit
        if da <= 0:
            out.append(a)
        if da * db < 0:
            out.append(a + (b - a) * da / (da - db))
    kept = [q for i, q in enumerate(out) if np.linalg.norm(q - out[i - 1]) > 0.01]  # no sliver edges
    return np.array(kept)


def _collar_inner(d: MountDesign) -> tuple[float, float, float]:
    """The collar's inside (link_wrist_roll): half width, top and bottom y, the TPU pads included."""
    gw, gh = d.gripper_section
    return gw / 2 + d.pad, d.gripper_centre_y - gh / 2 - d.pad, d.gripper_centre_y + gh / 2 + d.pad


def _side_toward_interface(d: MountDesign) -> float:
    """-1 or +1: the side (link_wrist_roll x) the interface plate lies on."""
    return float(np.sign(interface_in_wrist(d)[0, 3]) or 1.0)


def robot_clamp(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """A U collar over the gripper's body (TPU pads inside), open at the bottom where the insert closes it,
    carrying the interface plate the phone clamp bolts to on a riser from its upper side wall."""
    inner_x, y_top, y_bottom = _collar_inner(d)
    w = d.collar_wall
    collar = box((-inner_x - w, inner_x + w), (y_top - w, y_bottom), d.collar_z)
    collar -= box((-inner_x, inner_x), (y_top, y_bottom + 1), (d.collar_z[0] - 1, d.collar_z[1] + 1))
    side = _side_toward_interface(d)
    seat_x = side * (inner_x + w / 2)  # half into the wall, so the bridge fuses with it
    part = collar + _interface_riser(d, seat_x, (y_top - w, (y_top + y_bottom) / 2), d.collar_z)
    for x in (-inner_x - w / 2, inner_x + w / 2):  # M5 heat-set inserts in the legs' ends, for the insert's bolts
        bore = Solid.make_cylinder(M5_INSERT_BORE / 2, M5_INSERT_DEPTH,
                                   Plane((x, y_bottom + 0.01, sum(d.collar_z) / 2), z_dir=(0, -1, 0)))  # fmt: skip
        part -= bore
    return part


def robot_clamp_insert(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """The bar that closes the collar under the gripper: two M5 screws pull it (and its pad) against the body."""
    inner_x, _, y0 = _collar_inner(d)
    w = d.collar_wall
    part = box((-inner_x - w, inner_x + w), (y0, y0 + w), d.collar_z)
    for x in (-inner_x - w / 2, inner_x + w / 2):
        part -= Solid.make_cylinder(M5_CLEAR / 2, w + 2, Plane((x, y0 - 1, sum(d.collar_z) / 2), z_dir=(0, 1, 0)))
    return part


def robot_clamp_pad(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """TPU liner (print in TPU): a U channel between the collar and the gripper's top and sides."""
    gw, gh = d.gripper_section
    cy = d.gripper_centre_y
    z = (d.collar_z[0] + 1.0, d.collar_z[1] - 1.0)
    part = box((-gw / 2 - d.pad, gw / 2 + d.pad), (cy - gh / 2 - d.pad, cy + gh / 2), z)
    return part - box((-gw / 2, gw / 2), (cy - gh / 2, cy + gh / 2 + 1), (z[0] - 1, z[1] + 1))


def robot_clamp_insert_pad(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """TPU strip between the insert and the gripper's underside."""
    gw, gh = d.gripper_section
    y0 = d.gripper_centre_y + gh / 2
    return box((-gw / 2, gw / 2), (y0, y0 + d.pad), (d.collar_z[0] + 1.0, d.collar_z[1] - 1.0))


POLE_FLANGE = 11.0  # flange beyond the clamp's wall each side, for the M5 bolts (their heads clear the riser)


def _pole_clamp_half(d: MountDesign, upper: bool) -> Solid:
    r = d.pole_diameter / 2
    w = d.pole_clamp_wall
    y = (d.pole_y - r - w, d.pole_y) if upper else (d.pole_y, d.pole_y + r + w)
    half = box((-r - w - POLE_FLANGE, r + w + POLE_FLANGE), y, d.pole_z)
    half -= cylinder(r, (d.pole_z[0] - 1, d.pole_z[1] + 1), 0.0, d.pole_y)
    for x in (-r - w - 5.5, r + w + 5.5):
        for z in (d.pole_z[0] + 7.5, d.pole_z[1] - 7.5):
            hole = Solid.make_cylinder(
                M5_CLEAR / 2, 2 * (r + w) + 2, Plane((x, d.pole_y - r - w - 1, z), z_dir=(0, 1, 0))
            )
            half -= hole
            if not upper:  # hex pockets hold the M5 nuts under the bottom half
                nut = RegularPolygon(M5_NUT_AF / np.sqrt(3), 6)
                half -= extrude(Plane((x, d.pole_y + r + w + 0.01, z), z_dir=(0, -1, 0)) * nut, amount=4.5)
    return half


def grabber_clamp_top(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """Upper half of the clamp on the reacher-grabber's pole, carrying the same interface as the robot clamp on a
    riser from its flange's end, so the phone sits on the Stick exactly as on the robot."""
    r, w = d.pole_diameter / 2, d.pole_clamp_wall
    seat_x = _side_toward_interface(d) * (r + w + POLE_FLANGE - 0.5)
    return _pole_clamp_half(d, upper=True) + _interface_riser(d, seat_x, (d.pole_y - r - w, d.pole_y), d.pole_z)


def grabber_clamp_bottom(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    return _pole_clamp_half(d, upper=False)


# ---------------------------------------------------------------- fingertips and their silicone mould

TIP_CORE_D, TIP_SILICONE, TIP_LENGTH, TIP_COLLAR_D = 10.0, 2.0, 24.0, 20.0


def grabber_end(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """The part that replaces a reacher jaw's suction pad: a socket that slides over the jaw (two M3 screws
    through it) and a cylindrical core the silicone tip is moulded onto; the collar centres it in the mould."""
    jaw_w, jaw_t, depth = 16.0, 4.0, 22.0  # reacher jaw end (estimated; widen the socket for yours)
    socket = box((-jaw_w / 2 - 3, jaw_w / 2 + 3), (-jaw_t / 2 - 3, jaw_t / 2 + 3), (0.0, depth))
    socket -= box((-jaw_w / 2 - 0.2, jaw_w / 2 + 0.2), (-jaw_t / 2 - 0.2, jaw_t / 2 + 0.2), (-1.0, depth - 3))
    for z in (6.0, 15.0):
        socket -= Solid.make_cylinder(M3_CLEAR / 2, 20, Plane((0, -10, z), z_dir=(0, 1, 0)))
    collar = cylinder(TIP_COLLAR_D / 2, (depth, depth + 3))
    core = cylinder(TIP_CORE_D / 2, (depth + 3, depth + 3 + TIP_LENGTH))
    for z in (depth + 9, depth + 17):  # grooves the silicone locks into
        core -= cylinder(TIP_CORE_D / 2, (z, z + 2)) - cylinder(TIP_CORE_D / 2 - 1.0, (z, z + 2))
    return socket + collar + core


def tip_mould(d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """An open mould for two tips: fill each cavity with silicone, press a grabber end's core in until its collar
    sits on the rim, let it cure, pull it out."""
    cavity_d = TIP_CORE_D + 2 * TIP_SILICONE
    depth = TIP_LENGTH + TIP_SILICONE
    part = box((-25.0, 25.0), (-14.0, 14.0), (0.0, depth + 3))
    for x in (-12.0, 12.0):
        part -= cylinder(cavity_d / 2, (3.0, depth + 4), x)
        part -= cylinder(TIP_COLLAR_D / 2 + 0.3, (depth + 1.5, depth + 4), x)  # seat for the collar
        part -= Solid.make_cylinder(0.8, 30, Plane((x + cavity_d / 2 - 0.5, 0, depth - 1), z_dir=(1, 0, 0)))  # vent
    return part


# ---------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class PartSpec:
    name: str
    quantity: int
    material: str
    build: Callable[[Phone, MountDesign], Solid]
    placement: str  # "lens" (built in L), "wrist" (built in link_wrist_roll / the Stick's W) or "free"
    # rotations about x, y, z (deg) onto the bed; the two clamps with a riser stand on the end face where collar and
    # riser end flush: the robot clamp on its wrist end, the grabber clamp on its jaw end
    print_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    per_phone: bool = False


def _universal(fn):
    return lambda p, d: fn(d)


PARTS: dict[str, PartSpec] = {
    s.name: s
    for s in (
        PartSpec("phone_clamp_bottom", 2, "PLA/PETG", phone_clamp_bottom, "lens", per_phone=True),
        PartSpec("phone_clamp_top", 2, "PLA/PETG", phone_clamp_top, "lens", per_phone=True),
        PartSpec("knob", 4, "PLA/PETG", _universal(knob), "free"),
        PartSpec("robot_clamp", 1, "PETG", _universal(robot_clamp), "wrist"),
        PartSpec("robot_clamp_insert", 1, "PETG", _universal(robot_clamp_insert), "wrist"),
        PartSpec("robot_clamp_pad", 1, "TPU 95A", _universal(robot_clamp_pad), "wrist"),
        PartSpec("robot_clamp_insert_pad", 1, "TPU 95A", _universal(robot_clamp_insert_pad), "wrist"),
        PartSpec("grabber_clamp_top", 1, "PETG", _universal(grabber_clamp_top), "wrist", (180.0, 0.0, 0.0)),
        PartSpec("grabber_clamp_bottom", 1, "PETG", _universal(grabber_clamp_bottom), "wrist"),
        PartSpec("grabber_end", 2, "PETG", _universal(grabber_end), "free"),
        PartSpec("tip_mould", 1, "PLA", _universal(tip_mould), "free"),
    )
}


def build_part(name: str, p: Phone, d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """Part ``name`` in its placement frame (see ``PartSpec.placement``)."""
    return PARTS[name].build(p, d)


def in_wrist(name: str, solid: Solid, d: MountDesign = DEFAULT_DESIGN) -> Solid:
    """A part from :func:`build_part` placed in link_wrist_roll (the assembly); free parts stay where they are."""
    return located(solid, lens_in_wrist(d)) if PARTS[name].placement == "lens" else solid


# What each assembly is made of: the robot mount and the Stick share the phone clamp and its knobs.
ASSEMBLIES: dict[str, tuple[str, ...]] = {
    "robot": ("phone_clamp_bottom", "phone_clamp_top", "knob", "robot_clamp", "robot_clamp_insert", "robot_clamp_pad",
              "robot_clamp_insert_pad"),
    "stick": ("phone_clamp_bottom", "phone_clamp_top", "knob", "grabber_clamp_top", "grabber_clamp_bottom"),
}  # fmt: skip


def knob_seats(p: Phone, d: MountDesign = DEFAULT_DESIGN) -> list[np.ndarray]:
    """4x4 (mm, link_wrist_roll) of each knob of one phone clamp: on the cover's ears, nut side down."""
    top = p.depth + d.cover + 2.0  # the cover's ear blocks stand 2 mm proud of it
    return [lens_in_wrist(d) @ frame(np.eye(3), (x, y, top)) for x, y in _ears(p, d)]


def placed(name: str, solid: Solid, p: Phone, d: MountDesign = DEFAULT_DESIGN) -> dict[str, Solid]:
    """Part ``name`` (from :func:`build_part`) as it sits in an assembly, in link_wrist_roll: one instance, or
    ``knob_1`` and ``knob_2`` on the phone clamp's ears."""
    if name == "knob":
        return {f"knob_{i}": located(solid, seat) for i, seat in enumerate(knob_seats(p, d), start=1)}
    return {name: in_wrist(name, solid, d)}


def assembly(kind: str, p: Phone, d: MountDesign = DEFAULT_DESIGN) -> dict[str, Solid]:
    """Every printed part of the ``"robot"`` mount or the ``"stick"``, each placed in link_wrist_roll (W on the
    Stick)."""
    if kind not in ASSEMBLIES:
        raise ValueError(f"assembly must be one of {sorted(ASSEMBLIES)}, got {kind!r}")
    out: dict[str, Solid] = {}
    for name in ASSEMBLIES[kind]:
        out.update(placed(name, build_part(name, p, d), p, d))
    return out


def for_printing(name: str, solid: Solid) -> Solid:
    """``solid`` turned onto its print face and moved onto the bed (z >= 0, centred in x and y)."""
    rx, ry, rz = PARTS[name].print_pose
    shaped = solid.rotate(Axis.X, rx).rotate(Axis.Y, ry).rotate(Axis.Z, rz)
    bb = shaped.bounding_box()
    return shaped.moved(Location((-(bb.min.X + bb.max.X) / 2, -(bb.min.Y + bb.max.Y) / 2, -bb.min.Z)))


__all__ = [
    "ASSEMBLIES",
    "PARTS",
    "PartSpec",
    "assembly",
    "build_part",
    "for_printing",
    "in_wrist",
    "knob_seats",
    "placed",
]
