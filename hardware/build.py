"""``hardware build``: every part as STL (mm, on its print face) and STEP, a PNG of each and of both assemblies,
and ``assembly_robot.stl``: the robot mount as mounted, for checking it against the robot's own meshes.

Needs the ``[hardware]`` extra. Files are written to a temporary name and renamed, so an interrupted build
leaves no half-written part.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict
from pathlib import Path

import numpy as np
import trimesh

from stick_data.progress import progress_bar

from .design import DEFAULT_DESIGN, MountDesign, camera_in_wrist, lens_in_wrist, phone_box_in_lens
from .phones import Phone

STL_TOLERANCE_MM = 0.05
STL_ANGULAR_TOLERANCE = 0.2


def to_mesh(solid, tolerance: float = STL_TOLERANCE_MM) -> trimesh.Trimesh:
    """The build123d ``solid`` tessellated into a trimesh (mm)."""
    vertices, triangles = solid.tessellate(tolerance, STL_ANGULAR_TOLERANCE)
    mesh = trimesh.Trimesh(np.array([tuple(v) for v in vertices]), np.array(triangles), process=True)
    mesh.merge_vertices()
    return mesh


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def phone_mesh(p: Phone, d: MountDesign = DEFAULT_DESIGN) -> trimesh.Trimesh:
    """The phone's body as a box in link_wrist_roll (mm), for the assembly previews."""
    (x0, x1), (y0, y1), (z0, z1) = phone_box_in_lens(p)
    body = trimesh.creation.box(extents=(x1 - x0, y1 - y0, z1 - z0))
    body.apply_translation(((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2))
    body.apply_transform(lens_in_wrist(d))
    return body


def context_mesh(kind: str, d: MountDesign = DEFAULT_DESIGN) -> trimesh.Trimesh:
    """What the clamp grips, for the previews: the gripper's body section or a length of the reacher's pole."""
    if kind == "robot":
        gw, gh = d.gripper_section
        body = trimesh.creation.box(extents=(gw, gh, 100.0))
        body.apply_translation((0.0, d.gripper_centre_y, d.collar_z[0] + 50.0))
        return body
    pole = trimesh.creation.cylinder(radius=d.pole_diameter / 2, height=260.0)
    pole.apply_translation((0.0, d.pole_y, -40.0))
    return pole


def assembly_mesh(meshes: dict[str, trimesh.Trimesh], phone: trimesh.Trimesh) -> trimesh.Trimesh:
    """The placed parts and the phone's body as one mesh of separate closed bodies (mm, link_wrist_roll)."""
    return trimesh.util.concatenate([*meshes.values(), phone])


def build(p: Phone, out: str | Path, d: MountDesign = DEFAULT_DESIGN, step: bool = True, png: bool = True,
          only: list[str] | None = None) -> dict:  # fmt: skip
    """Write the parts for ``p`` on the mount variant ``d`` into ``out``; returns the manifest (also written as
    ``parts.json``). ``assembly_robot.stl`` comes with every build that has all of the robot mount's parts."""
    from build123d import export_step

    from . import parts
    from .render import render_assembly, render_part

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = only or list(parts.PARTS)
    unknown = sorted(set(names) - set(parts.PARTS))
    if unknown:
        raise ValueError(f"unknown part(s) {', '.join(unknown)}; known: {', '.join(parts.PARTS)}")
    manifest = {"robot": d.robot, "phone": asdict(p), "design": asdict(d),
                "camera_in_wrist_mm": camera_in_wrist(d).tolist(), "parts": {}}  # fmt: skip
    placed: dict[str, trimesh.Trimesh] = {}
    for name in progress_bar(names, desc=f"parts for {p.name} on {d.robot}", unit="part"):
        spec = parts.PARTS[name]
        solid = parts.build_part(name, p, d)
        placed.update({n: to_mesh(s) for n, s in parts.placed(name, solid, p, d).items()})
        printable = parts.for_printing(name, solid)
        mesh = to_mesh(printable)
        if not mesh.is_watertight:
            raise RuntimeError(f"{name}: the tessellated mesh is not watertight")
        _atomic_write(out / f"{name}.stl", lambda tmp, m=mesh: m.export(tmp, file_type="stl"))
        if step:
            _atomic_write(out / f"{name}.step", lambda tmp, s=printable: export_step(s, tmp))
        if png:
            _atomic_write(out / f"{name}.png", lambda tmp, m=mesh, n=name: render_part(m, n, tmp))
        manifest["parts"][name] = {
            "quantity": spec.quantity, "material": spec.material, "per_phone": spec.per_phone,
            "size_mm": [round(float(v), 2) for v in mesh.extents], "volume_cm3": round(float(mesh.volume) / 1000, 2),
        }  # fmt: skip
    phone = phone_mesh(p, d)
    if set(parts.ASSEMBLIES["robot"]) <= set(names):
        robot_side = {n: m for n, m in placed.items() if _base_name(n) in parts.ASSEMBLIES["robot"]}
        whole = assembly_mesh(robot_side, phone)
        _atomic_write(out / "assembly_robot.stl", lambda tmp: whole.export(tmp, file_type="stl"))
        manifest["assembly_robot"] = [*robot_side, "phone"]
    if png:
        for kind in ("robot", "stick"):
            shown = {n: m for n, m in placed.items() if _base_name(n) in parts.ASSEMBLIES[kind]}
            _atomic_write(out / f"assembly_{kind}.png",
                          lambda tmp, k=kind, m=shown: render_assembly(m, phone, camera_in_wrist(d), k,
                                                                       f"{p.name}, {d.robot}", tmp,
                                                                       context_mesh(k, d)))  # fmt: skip
    _atomic_write(out / "parts.json", lambda tmp: Path(tmp).write_text(json.dumps(manifest, indent=2)))
    return manifest


def _base_name(placed_name: str) -> str:
    """``knob_1`` -> ``knob``: the part a placed instance is of."""
    return "knob" if placed_name.startswith("knob_") else placed_name
