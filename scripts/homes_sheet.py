"""Contact sheets of numbered homes for docs/homes.md: per task family, 16 homes as the simulated Stretch's
iPhone sees them at evaluation start 0 (what a policy sees first), and one sheet of the same drawer homes from
behind the robot (the room, its furniture and lights).

    .venv/bin/python scripts/homes_sheet.py --out docs/img [--first-home 0] [--homes 16]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import sim  # noqa: F401  (first: chooses MuJoCo's GL backend, EGL where there is one)


def overview_camera(task) -> str:
    """A camera 2.3 m in front of the fixture and 1.5 m up, looking at its middle."""
    inward = task.inward()
    eye = task.origin - 2.3 * inward + np.array([0.0, 0.0, 1.5])
    target = task.origin + np.array([0.0, 0.0, 0.6])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    xy = " ".join(f"{v:.4f}" for v in (*right, *up))
    return f'    <camera name="overview" pos="{" ".join(f"{v:.4f}" for v in eye)}" xyaxes="{xy}" fovy="60"/>'


def tiles(task_name: str, homes: list[int], size: tuple[int, int], overview: bool = False) -> list[np.ndarray]:
    import mujoco

    from sim import tasks
    from sim.robot_env import StretchEnv

    out = []
    for h in homes:
        task = tasks.make(task_name, seed=h, home=h)
        if overview:
            task.scene_edits.append(lambda parts, task=task: parts.worldbody.append(overview_camera(task)))
        with StretchEnv(task, rgb_size=size) as env:
            if overview:
                env.model.vis.global_.offwidth = max(env.model.vis.global_.offwidth, size[0])
                with mujoco.Renderer(env.model, height=size[1], width=size[0]) as r:
                    r.update_scene(env.data, camera="overview")
                    rgb = r.render().copy()
            else:
                rgb = env.observe().rgb
        out.append(label(rgb, f"home {h}"))
    return out


def label(rgb: np.ndarray, text: str) -> np.ndarray:
    import cv2

    img = np.ascontiguousarray(rgb)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def sheet(images: list[np.ndarray], columns: int = 4) -> np.ndarray:
    rows = [np.concatenate(images[i : i + columns], axis=1) for i in range(0, len(images), columns)]
    return np.concatenate(rows, axis=0)


def main(argv: list[str] | None = None) -> int:
    import cv2

    from sim import tasks

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("docs/img"))
    p.add_argument("--first-home", type=int, default=0)
    p.add_argument("--homes", type=int, default=16)
    p.add_argument("--size", default="256x192")
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    homes = list(range(args.first_home, args.first_home + args.homes))
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, False) for name in tasks.names()] + [("drawer_open", True)]
    for name, overview in jobs:
        path = args.out / ("homes_rooms.png" if overview else f"homes_{name}.png")
        img = sheet(tiles(name, homes, size, overview))
        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"{path}: {img.shape[1]}x{img.shape[0]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
