"""Where to put the phone on a robot model: a grid search over the lens's place and tilt, judged on Hello Robot's
meshes (``hardware.clearance``) against the original Dobb-E view.

A pose is acceptable when the phone and the phone clamp (its cover and knobs included: the parts that move with
the lens) clear every link by ``MIN_CLEARANCE_MM``, no link other than the fingers covers more than
``MAX_LINK_COVERAGE`` of the image, the D405 is nowhere in it, and both fingertips are seen with the gripper open
and closed. Among those, the best puts the fingertips where the original's are, at the same apparent size: the
reference is the original pose (the ``stretch2`` variant) over the Stretch 2's own fingertips, which are the same
mesh as the SG3's. The robot clamp's riser follows the pose, so it is checked on the chosen pose, not here
(``tests/test_hardware_clearance.py``). Needs the ``[hardware]`` extra (build123d for the phone clamp).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import clearance as hc
from .design import MountDesign, lens_in_wrist, mount_design
from .mount_check import D405, OPENINGS, TipTarget, original_target
from .phones import Phone

GAP_HORIZON_MM = 40.0  # gaps beyond this are reported as inf


@dataclass(frozen=True)
class PoseScore:
    lens_on_wrist: tuple[float, float, float]
    tilt_deg: float
    clearance_mm: float  # smallest gap from the phone and its clamp to any link (sampled, so within a spacing)
    obstruction: float  # the largest share of the image one non-finger link covers
    d405: float  # the D405's share of the image
    tips_seen: bool  # every fingertip has pixels, open and closed
    position_error: float  # largest grasp-point offset from the target, as a fraction of the image size
    size_error: float  # largest relative difference of the tips' apparent size from the target

    @property
    def acceptable(self) -> bool:
        return (self.clearance_mm >= hc.MIN_CLEARANCE_MM and self.obstruction <= hc.MAX_LINK_COVERAGE
                and self.d405 == 0.0 and self.tips_seen)  # fmt: skip

    @property
    def error(self) -> float:
        return max(self.position_error, self.size_error)


class PoseJudge:
    """Scores lens poses for one robot model and phone; the meshes, rays and part samples are prepared once."""

    def __init__(self, robot: str, lens_parts: dict, target: TipTarget, spacing: float = 1.5):
        self.robot, self.target = robot, target
        self.links = {o: hc.robot_links(robot, o) for o in OPENINGS}
        self.scenes = {o: hc.Scene(links) for o, links in self.links.items()}
        self.link_points = {o: np.vstack([hc.Surface.of(m, spacing).points for m in links.values()])
                            for o, links in self.links.items()}  # fmt: skip
        self.parts = [hc.Surface.of(m, spacing) for m in lens_parts.values()]

    def score(self, design: MountDesign) -> PoseScore:
        gaps, obstruction, d405, seen, pos_err, size_err = [], 0.0, 0.0, True, 0.0, 0.0
        for opening in OPENINGS:
            gaps.append(self._gap(design, self.link_points[opening]))
            coverage = self.scenes[opening].view(design).coverage()
            obstruction = max([obstruction] + [c for n, c in coverage.items() if not hc.is_seen_link(n)])
            d405 = max(d405, coverage.get(D405, 0.0))
            seen &= all(coverage[n] > 0 for n in hc.FINGERTIP_LINKS)
            tips = hc.fingertips(design, self.links[opening])
            offset = np.abs(hc.grasp_point(tips) - self.target.grasp[opening])
            pos_err = max(pos_err, float(offset.max()))
            size = float(np.mean([t.size for t in tips.values()]))
            size_err = max(size_err, abs(size / self.target.size[opening] - 1))
        return PoseScore(tuple(map(float, design.lens_on_wrist)), float(design.tilt_deg), float(min(gaps)),
                         float(obstruction), float(d405), bool(seen), pos_err, size_err)  # fmt: skip

    def _gap(self, design: MountDesign, points: np.ndarray) -> float:
        """Smallest distance from the link samples to the lens-frame parts (negative: a link point inside one)."""
        t = np.linalg.inv(lens_in_wrist(design))
        local = points @ t[:3, :3].T + t[:3, 3]
        best = np.inf
        for part in self.parts:
            lo, hi = part.mesh.bounds[0] - GAP_HORIZON_MM, part.mesh.bounds[1] + GAP_HORIZON_MM
            near = local[np.all((local >= lo) & (local <= hi), axis=1)]
            if len(near) == 0:
                continue
            inside = hc._in_box(near, part.mesh.bounds[0], part.mesh.bounds[1])
            if len(inside) and part.mesh.contains(inside).any():
                return -1.0
            best = min(best, float(part.tree.query(near, distance_upper_bound=GAP_HORIZON_MM)[0].min()))
        return best


def lens_frame_parts(p: Phone, design: MountDesign) -> dict:
    """The phone and what holds it, as trimesh meshes in the lens frame L: they move with the lens."""
    from . import parts
    from .build import phone_mesh, to_mesh

    to_lens = np.linalg.inv(lens_in_wrist(design))
    out = {"phone": phone_mesh(p, design).apply_transform(to_lens)}
    for name in ("phone_clamp_bottom", "phone_clamp_top"):
        out[name] = to_mesh(parts.build_part(name, p, design))
    knob = to_mesh(parts.build_part("knob", p, design))
    for i, seat in enumerate(parts.knob_seats(p, design), start=1):
        out[f"knob_{i}"] = knob.copy().apply_transform(to_lens @ seat)
    return out


def search(robot: str, p: Phone, ys, zs, tilts, margin: float = hc.MIN_CLEARANCE_MM,
           target: TipTarget | None = None) -> list[PoseScore]:  # fmt: skip
    """Every pose of the grid (lens at x = 0: the image stays symmetric about the fingers), best first: acceptable
    poses that keep ``margin`` (mm) from every link by their error, then the other acceptable ones, then the rest."""
    base = mount_design(robot)
    judge = PoseJudge(robot, lens_frame_parts(p, base), target or original_target())
    scores = [judge.score(replace(base, lens_on_wrist=(0.0, float(y), float(z)), tilt_deg=float(t)))
              for y in ys for z in zs for t in tilts]  # fmt: skip
    return sorted(scores, key=lambda s: (not s.acceptable, s.clearance_mm < margin, s.error))
