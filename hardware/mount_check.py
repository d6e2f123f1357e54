"""The robot mount as built, checked against Hello Robot's meshes of the robot model it is for (``hardware check``).

For each gripper opening: the signed gap from every printed part of the robot mount and the phone's body to every
link at and below ``link_wrist_roll``, what share of the camera's image each link covers, and where the fingertips
appear and how large, next to the original Dobb-E view (the ``stretch2`` pose over the Stretch 2's fingertips,
which are the same mesh as the SG3's). Needs the ``[hardware]`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from . import clearance as hc
from .design import MountDesign, mount_design
from .phones import Phone

REFERENCE_ROBOT = "stretch2"  # the original Dobb-E robot and pose
D405 = "gripper_camera_link"
OPENINGS = ("open", "closed")
# The parts that grip the gripper's body: only they may touch it.
CLAMPING_PARTS = ("robot_clamp", "robot_clamp_insert", "robot_clamp_pad", "robot_clamp_insert_pad")
# Sampled surfaces meet within this when they touch (the collar's pads are cut to the body's measured section).
TOUCH_TOLERANCE_MM = 0.01
GAP_HORIZON_MM = 40.0  # gaps beyond this are not measured (inf)


@dataclass(frozen=True)
class TipTarget:
    """Where the fingertips should appear, per gripper opening: the grasp point (image fractions, x from the left,
    y from the top) and the tips' mean apparent size (fraction of the image width)."""

    grasp: dict[str, np.ndarray]
    size: dict[str, float]

    @classmethod
    def of(cls, robot: str, design: MountDesign) -> TipTarget:
        grasp, size = {}, {}
        for opening in OPENINGS:
            tips = hc.fingertips(design, hc.robot_links(robot, opening))
            grasp[opening] = hc.grasp_point(tips)
            size[opening] = float(np.mean([t.size for t in tips.values()]))
        return cls(grasp, size)


def original_target() -> TipTarget:
    """The original Dobb-E view: its pose over its robot's fingertips."""
    return TipTarget.of(REFERENCE_ROBOT, mount_design(REFERENCE_ROBOT))


@dataclass(frozen=True)
class OpeningCheck:
    gaps: dict[tuple[str, str], float]  # (part, link) -> signed gap (mm; negative: overlap)
    coverage: dict[str, float]  # every mesh in the view -> share of the image
    tips: dict[str, hc.Tip]


@dataclass(frozen=True)
class MountReport:
    robot: str
    phone: str
    design: MountDesign
    clamped_link: str
    openings: dict[str, OpeningCheck]
    target: TipTarget

    def link_clearance(self, opening: str, parts: tuple[str, ...] | None = None) -> dict[str, tuple[str, float]]:
        """Per link: the nearest of ``parts`` (default: all of them) and its gap."""
        out: dict[str, tuple[str, float]] = {}
        for (part, link), gap in self.openings[opening].gaps.items():
            if (parts is None or part in parts) and (link not in out or gap < out[link][1]):
                out[link] = (part, gap)
        return out

    def tip_errors(self, opening: str) -> tuple[np.ndarray, float]:
        """The grasp point's offset from the original's (image fractions) and the tips' relative size difference."""
        tips = self.openings[opening].tips
        size = float(np.mean([t.size for t in tips.values()]))
        return hc.grasp_point(tips) - self.target.grasp[opening], size / self.target.size[opening] - 1

    def failures(self) -> list[str]:
        """Every rule the mount breaks, in words; empty when it passes."""
        out = []
        for opening, check in self.openings.items():
            for (part, link), gap in check.gaps.items():
                limit = -TOUCH_TOLERANCE_MM if self.may_touch(part, link) else hc.MIN_CLEARANCE_MM
                if gap < limit:
                    out.append(f"{opening}: {part} is {gap:.2f} mm from {link} (needs >= {max(limit, 0):g} mm)")
            links = {link for _, link in check.gaps}
            for name, share in check.coverage.items():
                # the fingers are meant to be seen; the mount and the D405 never; any other link hardly
                limit = hc.MAX_LINK_COVERAGE if name in links and name != D405 else 0.0
                if share > limit and not hc.is_seen_link(name):
                    out.append(f"{opening}: {name} covers {100 * share:.2f} % of the image (at most {100 * limit:g} %)")
            for tip in hc.FINGERTIP_LINKS:
                if check.coverage.get(tip, 0.0) == 0.0:
                    out.append(f"{opening}: {tip} is not seen")
        return out

    def may_touch(self, part: str, link: str) -> bool:
        return part in CLAMPING_PARTS and link == self.clamped_link

    def passes(self) -> bool:
        return not self.failures()

    def text(self) -> str:
        d = self.design
        lines = [f"{self.robot} mount, {self.phone}: lens at {list(d.lens_on_wrist)} mm in link_wrist_roll, "
                 f"tilted {d.tilt_deg:g} deg; the clamp grips {self.clamped_link}"]  # fmt: skip
        lens_side = tuple(sorted({part for part, _ in self.openings[OPENINGS[0]].gaps} - set(CLAMPING_PARTS)))
        for opening, check in self.openings.items():
            lines.append(f"gripper {opening}: gap to the nearest part of the collar / of the phone and its clamp")
            lines.append(f"  {'link':30s} {'collar':>30s} {'phone side':>30s} {'image':>8s}")
            by_group = [self.link_clearance(opening, group) for group in (CLAMPING_PARTS, lens_side)]
            for link in by_group[0]:
                cells = [f"{_mm(g[link][1])} {g[link][0]}" for g in by_group]
                lines.append(f"  {link:30s} {cells[0]:>30s} {cells[1]:>30s} {100 * check.coverage.get(link, 0):6.2f} %")
            offset, size = self.tip_errors(opening)
            for name, tip in check.tips.items():
                lines.append(f"  {name}: centre ({tip.centre[0]:.3f}, {tip.centre[1]:.3f}), size {tip.size:.4f}")
            lines.append(f"  grasp point {np.round(offset * 100, 2).tolist()} % of the image from the original's, "
                         f"tips {100 * size:+.2f} % in size")  # fmt: skip
        failures = self.failures()
        lines.append("PASS" if not failures else "FAIL:\n  " + "\n  ".join(failures))
        return "\n".join(lines)


def robot_mount_meshes(robot: str, p: Phone) -> dict:
    """The robot mount's printed parts and the phone's body (trimesh, mm, link_wrist_roll) for ``robot``'s
    variant."""
    from . import parts
    from .build import phone_mesh, to_mesh

    d = mount_design(robot)
    meshes = {name: to_mesh(solid) for name, solid in parts.assembly("robot", p, d).items()}
    meshes["phone"] = phone_mesh(p, d)
    return meshes


def check_opening(robot: str, opening: str, parts: dict[str, hc.Surface], design: MountDesign) -> OpeningCheck:
    """Gaps, image coverage and fingertips of ``parts`` (surfaces of the mount's meshes) on ``robot``."""
    links = hc.robot_links(robot, opening)
    gaps = {(part, link): hc.clearance(surface, ls, within=GAP_HORIZON_MM)
            for part, surface in parts.items() for link, ls in hc.link_surfaces(robot, opening).items()}  # fmt: skip
    coverage = hc.camera_view(design, {**links, **{n: s.mesh for n, s in parts.items()}}).coverage()
    return OpeningCheck(gaps, coverage, hc.fingertips(design, links))


def _mm(gap: float) -> str:
    return "> 40 mm" if not np.isfinite(gap) else f"{gap:.2f} mm"


@cache
def mount_report(robot: str, p: Phone) -> MountReport:
    """Check ``robot``'s mount variant, built for phone ``p``, against that robot model's meshes (cached)."""
    design = mount_design(robot)
    parts = {name: hc.Surface.of(mesh) for name, mesh in robot_mount_meshes(robot, p).items()}
    openings = {o: check_opening(robot, o, parts, design) for o in OPENINGS}
    return MountReport(robot, p.name, design, hc.robot_model(robot).clamped_link, openings, original_target())
