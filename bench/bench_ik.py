"""IK for the control loop: ours (``robot_server.kinematics``) against pytorch-kinematics' ``PseudoInverseIK``
and ``ikpy``, on the same chain (``base_x_root -> iphone_camera`` of the robot server's URDF) and the same
goals: 5 cm / 10 degree camera steps from random in-limit joints, one goal per call as the loop solves them.

Every solver is judged by the same check: FK of its answer within 1 mm and 0.5 deg of the goal, joints
within the URDF's limits. ``in wrist limits`` also counts answers inside formats.md's wrist ranges, which
only our solver enforces (the others may return another, out-of-range wrist solution).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import sim  # noqa: F401  first: chooses MuJoCo's GL backend before anything imports mujoco
from hardware.stretch.urdf import write_urdf
from robot_server.kinematics import EXPAND, StretchKinematics, q_from_state, state_from_q
from sim.stretch import StretchJointState
from stick_data import pose

GOALS = 100
STEP_M, STEP_DEG = 0.05, 10.0
MARGIN = np.array([0.1, 0.1, 0.1, 0.2, 0.2, 0.2])  # seeds this far inside the limits keep every step reachable
POSITION_OK_M, ROTATION_OK_DEG = 1e-3, 0.5

Solver = Callable[[np.ndarray, StretchJointState], np.ndarray]  # (goal 4x4, seed) -> 9 chain joints


@dataclass(frozen=True)
class Problem:
    seed: StretchJointState
    goal: np.ndarray


def problems(kin: StretchKinematics, n: int = GOALS, seed: int = 0) -> list[Problem]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        start = state_from_q(EXPAND @ rng.uniform(kin.lower + MARGIN, kin.upper - MARGIN))
        d, r = rng.normal(size=3), rng.normal(size=3)
        step = pose.make_transform(pose.rotvec_to_matrix(np.radians(STEP_DEG) * r / np.linalg.norm(r)),
                                   STEP_M * d / np.linalg.norm(d))  # fmt: skip
        out.append(Problem(start, kin.camera_pose(start) @ step))
    return out


def ours(kin: StretchKinematics) -> Solver:
    return lambda goal, seed: q_from_state(kin.ik(goal, seed).state)


def pytorch_kinematics(kin: StretchKinematics, seeded: bool) -> Solver:
    """``PseudoInverseIK`` as dependencies.md measured it (100 iterations, 10 random restarts) or seeded with
    the current joints (1 start, as ours); its solver object is built once, like ours."""
    import pytorch_kinematics as pk
    import torch

    limits = torch.tensor(np.array(kin.chain.get_joint_limits()).T)
    torch.manual_seed(0)  # the random restarts
    solver = pk.PseudoInverseIK(
        kin.chain, max_iterations=100, num_retries=None if seeded else 10, joint_limits=limits,
        retry_configs=torch.zeros(1, 9, dtype=torch.float64) if seeded else None,
        pos_tolerance=POSITION_OK_M, rot_tolerance=np.radians(ROTATION_OK_DEG), early_stopping_any_converged=True,
    )  # fmt: skip

    def solve(goal: np.ndarray, seed: StretchJointState) -> np.ndarray:
        if seeded:
            solver.initial_config = torch.tensor(q_from_state(seed)[None])
        sol = solver.solve(pk.Transform3d(matrix=torch.tensor(goal[None])))
        best = int(torch.argmin(sol.err_pos[0] + sol.err_rot[0]))
        return sol.solutions[0, best].numpy()

    return solve


def ikpy_solver(kin: StretchKinematics, workdir: Path) -> Solver:
    """ikpy on the same chain, the path through the tree given explicitly (the base link has many children)."""
    import ikpy.chain

    names = kin.chain.get_frame_names(exclude_fixed=False)
    joints = [kin.chain.find_frame(name).joint for name in names[1:]]
    elements = [names[0], *[e for joint, name in zip(joints, names[1:], strict=True) for e in (joint.name, name)]]
    active = np.array([False, *[joint.joint_type != "fixed" for joint in joints]])  # ikpy's origin link first
    path = str(write_urdf(workdir / "stretch_iphone.urdf"))
    chain = ikpy.chain.Chain.from_urdf_file(path, base_elements=elements, active_links_mask=active)

    def solve(goal: np.ndarray, seed: StretchJointState) -> np.ndarray:
        full = np.zeros(len(chain.links))
        full[active] = q_from_state(seed)
        return np.asarray(chain.inverse_kinematics_frame(goal, initial_position=full, orientation_mode="all"))[active]

    return solve


def measure(kin: StretchKinematics, solve: Solver, cases: list[Problem]) -> dict:
    """Time per solve and the shared FK check of every answer."""
    times, checks = [], []
    for case in cases:
        t0 = time.perf_counter()
        q = solve(case.goal, case.seed)
        times.append(time.perf_counter() - t0)
        checks.append(check(kin, q, case.goal))
    ms = np.array(times) * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "converged": sum(c[0] for c in checks), "in_wrist_limits": sum(c[1] for c in checks),
            "goals": len(cases)}  # fmt: skip


def check(kin: StretchKinematics, q: np.ndarray, goal: np.ndarray) -> tuple[bool, bool]:
    """(FK within the error goals and q within the URDF limits, and also within the wrist limits)."""
    t = kin.fk(q)
    position = np.linalg.norm(t[:3, 3] - goal[:3, 3])
    rotation = np.degrees(np.linalg.norm(pose.matrix_to_rotvec(t[:3, :3].T @ goal[:3, :3])))
    low, high = (np.array(v) for v in kin.chain.get_joint_limits())
    ok = (
        position < POSITION_OK_M and rotation < ROTATION_OK_DEG and bool(np.all((q >= low - 1e-9) & (q <= high + 1e-9)))
    )
    x = np.array([q[0], q[1], q[2:6].sum(), *q[6:]])
    return ok, ok and bool(np.all((x >= kin.lower - 1e-9) & (x <= kin.upper + 1e-9)))


def run(goals: int = GOALS) -> dict:
    kin = StretchKinematics()
    cases = problems(kin, goals)
    with tempfile.TemporaryDirectory() as tmp:
        solvers = {
            "ours (DLS, seeded, 6 variables)": ours(kin),
            "pytorch-kinematics PseudoInverseIK, 10 random restarts": pytorch_kinematics(kin, seeded=False),
            "pytorch-kinematics PseudoInverseIK, seeded": pytorch_kinematics(kin, seeded=True),
            "ikpy (scipy least_squares), seeded": ikpy_solver(kin, Path(tmp)),
        }
    q = q_from_state(cases[0].seed)
    return {
        "solvers": {name: measure(kin, solve, cases) for name, solve in solvers.items()},
        "fk_jacobian_ms": {"ours (numpy, frozen chain)": _time(lambda: kin.jacobian(q)),
                           "pytorch-kinematics chain.jacobian": _time(lambda: _pk_jacobian(kin, q))},
    }  # fmt: skip


def _pk_jacobian(kin: StretchKinematics, q: np.ndarray) -> np.ndarray:
    import torch

    return kin.chain.jacobian(torch.tensor(q[None]), ret_eef_pose=True)[0].numpy()


def _time(f: Callable[[], object], n: int = 200) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n * 1e3


def markdown(r: dict) -> str:
    rows = [
        f"| {name} | {m['median_ms']:.2f} | {m['p95_ms']:.2f} | {m['converged']}/{m['goals']} | "
        f"{m['in_wrist_limits']}/{m['goals']} |"
        for name, m in r["solvers"].items()
    ]
    fk = ", ".join(f"{name} {ms:.3f} ms" for name, ms in r["fk_jacobian_ms"].items())
    goals = next(iter(r["solvers"].values()))["goals"]
    return "\n".join([
        "## IK (robot_server)\n",
        f"{goals} goals, {STEP_M * 100:.0f} cm / {STEP_DEG:.0f} deg camera steps from random joints; converged = FK "
        f"of the answer within {POSITION_OK_M * 1e3:.0f} mm / {ROTATION_OK_DEG} deg and the URDF limits.\n",
        "| solver | median ms | p95 ms | converged | in wrist limits |",
        "|---|---|---|---|---|",
        *rows,
        f"\nFK + Jacobian per call: {fk}.\n",
    ])  # fmt: skip


if __name__ == "__main__":
    print(markdown(run()))
