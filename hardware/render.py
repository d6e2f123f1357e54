"""Offscreen PNG previews of part meshes and of the assemblies (matplotlib, flat-shaded triangles)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

LIGHT = np.array([0.4, -0.5, 0.77])
COLOURS = {
    "phone_clamp": (0.93, 0.55, 0.17), "robot_clamp": (0.22, 0.52, 0.80), "pad": (0.15, 0.15, 0.15),
    "grabber_clamp": (0.30, 0.68, 0.40), "phone": (0.35, 0.35, 0.38), "default": (0.80, 0.62, 0.25),
}  # fmt: skip


def _colour(name: str) -> tuple[float, float, float]:
    if "pad" in name:
        return COLOURS["pad"]
    return next((c for k, c in COLOURS.items() if name.startswith(k)), COLOURS["default"])


def _add(ax, mesh, colour, alpha=1.0, view_dir=None) -> None:
    tris = mesh.vertices[mesh.faces]
    normals = mesh.face_normals
    light = LIGHT / np.linalg.norm(LIGHT)
    shade = 0.35 + 0.65 * np.clip(np.abs(normals @ light), 0, 1)
    colours = np.clip(np.outer(shade, colour), 0, 1)
    ax.add_collection3d(Poly3DCollection(tris, facecolors=np.c_[colours, np.full(len(tris), alpha)], edgecolors="none"))


def _frame(ax, points: np.ndarray) -> None:
    lo, hi = points.min(0), points.max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.02
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()


def render_part(mesh, name: str, path, size_px: int = 480) -> None:
    fig = plt.figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(elev=28, azim=-58)
    _add(ax, mesh, _colour(name))
    _frame(ax, mesh.vertices)
    ext = mesh.extents
    fig.text(0.5, 0.04, f"{name}  {ext[0]:.0f} x {ext[1]:.0f} x {ext[2]:.0f} mm (as printed)", ha="center", fontsize=10)
    fig.subplots_adjust(0, 0.06, 1, 1)
    fig.savefig(path, format="png", bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)


# link_wrist_roll turned half a turn about z for the picture, so that the phone's lens end (-y) is up.
UPRIGHT = np.diag([-1.0, -1.0, 1.0, 1.0])


def render_assembly(placed: dict, phone, camera: np.ndarray, kind: str, phone_name: str, path, context=None,
                    size_px: int = 640) -> None:  # fmt: skip
    """The phone in its clamp on the robot's wrist (``kind="robot"``) or on the Stick's pole (``"stick"``):
    ``placed``, the assembly's meshes in link_wrist_roll, drawn with the camera's optical axis toward the
    fingers; ``context``: a mesh drawn translucent (the gripper's body, the pole)."""
    fig = plt.figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(elev=15, azim=-130, vertical_axis="y")
    pts = []
    for mesh, colour, alpha in [(phone, COLOURS["phone"], 0.5)] + [(m, _colour(n), 1.0) for n, m in placed.items()]:
        shown = mesh.copy().apply_transform(UPRIGHT)
        _add(ax, shown, colour, alpha)
        pts.append(shown.vertices)
    if context is not None:
        _add(ax, context.copy().apply_transform(UPRIGHT), (0.7, 0.7, 0.72), alpha=0.25)
    cam = UPRIGHT @ camera
    origin, look = cam[:3, 3], -cam[:3, 2]
    tip = origin + 150.0 * look
    ax.plot(*zip(origin, tip, strict=True), color="crimson", lw=2)
    ax.text(*tip, "  camera axis\n  (toward the fingers)", color="crimson", fontsize=9)
    _frame(ax, np.vstack(pts + [tip[None]]))
    title = "robot mount on the Stretch wrist" if kind == "robot" else "Stick: phone clamp on the grabber's pole"
    fig.text(0.5, 0.03, f"{title} ({phone_name}); link_wrist_roll frame", ha="center", fontsize=10)
    fig.subplots_adjust(0, 0.05, 1, 1)
    fig.savefig(path, format="png", bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
