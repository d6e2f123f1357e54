"""The printed mount checked against Hello Robot's own meshes: clearance to every link, and the phone's view.

Needs trimesh (the ``[hardware]`` extra), yourdfpy and the ``hello-robot-stretch-urdf`` package (``stretch_urdf``).
Everything is in millimetres in ``link_wrist_roll``, where the mount's design lives.

- ``robot_links``: the visual meshes of ``link_wrist_roll`` and every link below it, placed by the URDF's forward
  kinematics with the fingers open or closed. Hello Robot's meshes are not all watertight, so nothing here trusts
  their inside: distances come from surface samples refined on the triangles, and "inside" is asked only of our
  own (watertight) parts.
- ``clearance``: the signed gap between a printed part and a link (negative: the link's surface is that deep
  inside the part).
- ``camera_view``: a ray-cast image from the phone's camera (67 degree HFOV, 4:3, the upright landscape frame N),
  labelled by what each ray hits first; ``fingertips``: where the fingertips project and how large.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from stick_data.pose import LANDSCAPE_FILE_IN_CAMERA_LINK

from .design import MountDesign, camera_link_in_wrist
from .iphone import IPHONE_HFOV_DEG
from .stretch.joints import FINGER_JOINTS

WRIST_LINK = "link_wrist_roll"
FINGERTIP_LINKS = ("link_gripper_fingertip_left", "link_gripper_fingertip_right")
# Links the camera is meant to see (the fingers reaching into the view and their tips); every other link is
# an obstruction.
SEEN_PREFIXES = ("link_gripper_finger", "link_aruco_fingertip")
MIN_CLEARANCE_MM = 2.0
MAX_LINK_COVERAGE = 0.01
SAMPLE_SPACING_MM = 1.0  # surface samples this far apart, then refined on the triangles near the closest pairs
REFINED_PAIRS = 64  # how many of the closest sampled points are measured exactly
IMAGE_ASPECT = 4 / 3


@dataclass(frozen=True)
class RobotModel:
    """One Stretch model's end of arm (its URDF is ``hardware.stretch.urdf.urdf_path``): which link the robot clamp
    grips, and the finger angle (rad, both ``FINGER_JOINTS``) with the gripper open and closed."""

    clamped_link: str
    openings: dict[str, float] = field(default_factory=dict)


ROBOT_MODELS: dict[str, RobotModel] = {
    # Standard gripper on the Dex Wrist: its pads meet at -0.0496 rad (beyond, the tips pass through each other);
    # 0.3 rad opens the tips' inner faces 126 mm apart.
    "stretch2": RobotModel("link_straight_gripper", {"open": 0.3, "closed": -0.049}),
    # SG3: 0 = the pads touch (0.97 mm apart on the meshes), 0.3 = GRIPPER_OPEN (inner faces 98 mm apart).
    "stretch3": RobotModel("link_gripper_s3_body", {"open": 0.3, "closed": 0.0}),
}


def robot_model(robot: str) -> RobotModel:
    try:
        return ROBOT_MODELS[robot]
    except KeyError:
        raise ValueError(f"robot model must be one of {sorted(ROBOT_MODELS)}, got {robot!r}") from None


@cache
def _urdf(robot: str):
    import yourdfpy

    from .stretch.urdf import urdf_path

    return yourdfpy.URDF.load(str(urdf_path(robot)), build_scene_graph=True, load_meshes=False,
                              build_collision_scene_graph=False)  # fmt: skip


def _links_below(urdf, link: str) -> list[str]:
    children: dict[str, list[str]] = {}
    for j in urdf.robot.joints:
        children.setdefault(j.parent, []).append(j.child)
    out = [link]
    for name in out:
        out += children.get(name, [])
    return out


@cache
def _visual_mesh(path: str, scale: tuple[float, ...] | None) -> trimesh.Trimesh:
    mesh = trimesh.load(path, force="mesh")
    if scale is not None:
        mesh.apply_scale(scale)
    return mesh


@cache
def robot_links(robot: str, opening: str) -> dict[str, trimesh.Trimesh]:
    """Visual meshes (mm, ``link_wrist_roll``) of that link and every link below it, fingers ``opening``
    (``"open"`` | ``"closed"``). Cached: treat them as read-only."""
    model = robot_model(robot)
    if opening not in model.openings:
        raise ValueError(f"opening must be one of {sorted(model.openings)}, got {opening!r}")
    from .stretch.urdf import urdf_path

    urdf = _urdf(robot)
    urdf.update_cfg({j: float(model.openings[opening]) for j in FINGER_JOINTS})
    folder = urdf_path(robot).parent
    links: dict[str, trimesh.Trimesh] = {}
    for name in _links_below(urdf, WRIST_LINK):
        parts = []
        for visual in urdf.link_map[name].visuals:
            if visual.geometry.mesh is None:
                continue
            m = visual.geometry.mesh
            scale = None if m.scale is None else tuple(np.broadcast_to(m.scale, 3).tolist())
            mesh = _visual_mesh(str(folder / m.filename), scale).copy()
            origin = np.eye(4) if visual.origin is None else visual.origin
            mesh.apply_transform(urdf.get_transform(name, WRIST_LINK) @ origin)
            mesh.apply_scale(1000.0)
            parts.append(mesh)
        if parts:
            links[name] = trimesh.util.concatenate(parts)
    return links


@cache
def link_surfaces(robot: str, opening: str) -> dict[str, Surface]:
    """:class:`Surface` of every mesh of :func:`robot_links` (cached)."""
    return {name: Surface.of(mesh) for name, mesh in robot_links(robot, opening).items()}


# ---------------------------------------------------------------- clearance


@dataclass(frozen=True)
class Surface:
    """A mesh with its surface samples and their k-d tree, built once per mesh."""

    mesh: trimesh.Trimesh
    points: np.ndarray
    tree: cKDTree

    @classmethod
    def of(cls, mesh: trimesh.Trimesh, spacing: float = SAMPLE_SPACING_MM) -> Surface:
        count = int(np.ceil(mesh.area / spacing**2))
        samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
        points = np.vstack([samples, mesh.vertices])
        return cls(mesh, points, cKDTree(points))


def clearance(part: Surface, link: Surface, within: float = 10.0) -> float:
    """Signed gap (mm) between a watertight printed ``part`` and a robot ``link``: the smallest distance between
    their surfaces, or minus the deepest the link's surface reaches inside the part. ``inf`` when they are more
    than ``within`` apart."""
    lo = np.maximum(part.mesh.bounds[0], link.mesh.bounds[0]) - within
    hi = np.minimum(part.mesh.bounds[1], link.mesh.bounds[1]) + within
    if np.any(lo > hi):
        return np.inf
    in_part_box = _in_box(link.points, part.mesh.bounds[0], part.mesh.bounds[1])
    if len(in_part_box):
        inside = in_part_box[part.mesh.contains(in_part_box)]
        if len(inside):
            deepest = _nearest_first(inside, -part.tree.query(inside)[0])
            return -float(trimesh.proximity.closest_point(part.mesh, deepest)[1].max())
    near_part = _in_box(part.points, lo, hi)
    sampled, nearest = link.tree.query(near_part, distance_upper_bound=within)
    close = np.isfinite(sampled)
    if not close.any():
        return _part_inside_link(part, link)
    # The sampled pairs overestimate the gap by up to a spacing: measure the closest ones exactly, both ways.
    order = np.argsort(sampled[close])[:REFINED_PAIRS]
    part_side = near_part[close][order]
    link_side = link.points[nearest[close][order]]
    gap_to_link = trimesh.proximity.closest_point(link.mesh, part_side)[1].min()
    gap_to_part = trimesh.proximity.closest_point(part.mesh, link_side)[1].min()
    return float(min(gap_to_link, gap_to_part))


def _in_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return points[np.all((points >= lo) & (points <= hi), axis=1)]


def _nearest_first(points: np.ndarray, key: np.ndarray, count: int = REFINED_PAIRS) -> np.ndarray:
    """The ``count`` points of smallest ``key``: where two surfaces touch over an area, any of them will do."""
    if len(points) <= count:
        return points
    return points[np.argpartition(key, count)[:count]]


def _part_inside_link(part: Surface, link: Surface, pitch: float = 1.0) -> float:
    """A part with no link surface near it can still sit wholly inside the link. The link's mesh may have holes,
    so its voxels are closed (gaps of a few voxels bridged) before their inside is filled."""
    from scipy import ndimage

    if np.any(part.mesh.bounds[0] < link.mesh.bounds[0]) or np.any(part.mesh.bounds[1] > link.mesh.bounds[1]):
        return np.inf
    grid = link.mesh.voxelized(pitch=pitch)
    shell = np.pad(grid.matrix, 3)
    solid = ndimage.binary_fill_holes(ndimage.binary_closing(shell, iterations=2))[3:-3, 3:-3, 3:-3]
    index = grid.points_to_indices(part.mesh.vertices[:1])[0]
    inside = np.all((index >= 0) & (index < solid.shape)) and solid[tuple(index)]
    return -np.inf if inside else np.inf


# ---------------------------------------------------------------- the camera's view


def view_in_wrist(design: MountDesign) -> np.ndarray:
    """4x4 (mm) of the upright landscape camera frame N in link_wrist_roll: x image right, y image up, looking
    along -z."""
    t = camera_link_in_wrist(design)
    t[:3, :3] = t[:3, :3] @ LANDSCAPE_FILE_IN_CAMERA_LINK
    return t


def _half_tangents(hfov_deg: float = IPHONE_HFOV_DEG) -> tuple[float, float]:
    tx = float(np.tan(np.radians(hfov_deg) / 2))
    return tx, tx / IMAGE_ASPECT


def pixel_rays(width: int = 64, height: int = 48) -> np.ndarray:
    """(height, width, 3) unit ray directions in N through the pixel centres, row 0 at the image's top."""
    tx, ty = _half_tangents()
    u = ((np.arange(width) + 0.5) / width * 2 - 1) * tx
    v = (1 - (np.arange(height) + 0.5) / height * 2) * ty
    uu, vv = np.meshgrid(u, v)
    d = np.stack([uu, vv, -np.ones_like(uu)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass(frozen=True)
class View:
    """What each pixel of the ray-cast image sees first: ``labels[row, col]`` indexes ``names`` (-1: nothing)."""

    names: tuple[str, ...]
    labels: np.ndarray

    def coverage(self) -> dict[str, float]:
        """Fraction of the image each named mesh covers."""
        counts = np.bincount(self.labels[self.labels >= 0].ravel(), minlength=len(self.names))
        return {n: float(c) / self.labels.size for n, c in zip(self.names, counts, strict=True)}


class Scene:
    """Named meshes (mm, link_wrist_roll) joined once, so that many camera poses can be ray-cast over them."""

    def __init__(self, meshes: dict[str, trimesh.Trimesh]):
        self.names = tuple(meshes)
        self.mesh = trimesh.util.concatenate([meshes[n] for n in self.names])
        self.owner = np.repeat(np.arange(len(self.names)), [len(meshes[n].faces) for n in self.names])

    def view(self, design: MountDesign, width: int = 64, height: int = 48) -> View:
        """The phone camera's image: which mesh each pixel's ray meets first."""
        n = view_in_wrist(design)
        dirs = pixel_rays(width, height).reshape(-1, 3) @ n[:3, :3].T
        first = self.mesh.ray.intersects_first(np.broadcast_to(n[:3, 3], dirs.shape), dirs)
        labels = np.where(first >= 0, self.owner[np.maximum(first, 0)], -1)
        return View(self.names, labels.reshape(height, width))


def camera_view(design: MountDesign, meshes: dict[str, trimesh.Trimesh], width: int = 64, height: int = 48) -> View:
    """Ray-cast the phone camera's image over ``meshes`` (mm, link_wrist_roll)."""
    return Scene(meshes).view(design, width, height)


@dataclass(frozen=True)
class Tip:
    """A fingertip in the image: its centroid's projection (fractions of the width from the left and of the
    height from the top) and its apparent size (its bounding sphere's diameter over its distance from the lens,
    as a fraction of the image width), which is what a policy sees of it wherever it lies in the frame."""

    centre: tuple[float, float]
    size: float


def project(design: MountDesign, points: np.ndarray) -> np.ndarray:
    """(N, 2) image coordinates (fractions of the width from the left and of the height from the top) of points
    in link_wrist_roll (mm); points behind the camera come out as NaN."""
    n = view_in_wrist(design)
    local = (np.atleast_2d(points) - n[:3, 3]) @ n[:3, :3]
    depth = -local[:, 2]
    tx, ty = _half_tangents()
    safe = np.where(depth > 0, depth, np.nan)
    return np.column_stack([(local[:, 0] / safe / tx + 1) / 2, (1 - local[:, 1] / safe / ty) / 2])


def fingertips(design: MountDesign, links: dict[str, trimesh.Trimesh]) -> dict[str, Tip]:
    """Each fingertip's place and apparent size in the image (occlusion not considered: ``View`` says that)."""
    lens = camera_link_in_wrist(design)[:3, 3]
    tx, _ = _half_tangents()
    out = {}
    for name in FINGERTIP_LINKS:
        mesh = links[name]
        centre = mesh.centroid
        radius = float(mesh.bounding_sphere.primitive.radius)
        size = 2 * radius / float(np.linalg.norm(centre - lens)) / (2 * tx)
        out[name] = Tip(tuple(project(design, centre)[0].tolist()), size)
    return out


def grasp_point(tips: dict[str, Tip]) -> np.ndarray:
    """The midpoint of the fingertips in the image: where the gripper closes, whatever the fingers' shape."""
    return np.mean([t.centre for t in tips.values()], axis=0)


def is_seen_link(name: str) -> bool:
    """Whether the camera is meant to see link ``name`` (a finger or its tip); any other link is an obstruction."""
    return name.startswith(SEEN_PREFIXES)
