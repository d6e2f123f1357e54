"""The report folder of a demo or evaluation: ``report.md``, the camera paths over the scene, a frame strip
of one success and one failure (from the robot server's episode logs), and the training curve."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from stick_data.r3d import R3DReader  # noqa: E402

from .evaluation import Episode, table  # noqa: E402


def camera_paths_png(episodes: list[Episode], grasp_world: np.ndarray, path: Path, title: str) -> Path:
    """Top and side views of every episode's camera path in the world, green for successes, red otherwise."""
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 4.8))
    for e in episodes:
        p = e.world_path
        colour = "tab:green" if e.result.success else "tab:red"
        top.plot(p[:, 0], p[:, 1], color=colour, lw=1.2, alpha=0.8)
        side.plot(p[:, 0], p[:, 2], color=colour, lw=1.2, alpha=0.8)
        for ax, (i, j) in ((top, (0, 1)), (side, (0, 2))):
            ax.plot(p[0, i], p[0, j], "o", color=colour, ms=4)
            ax.annotate(str(e.result.start), (p[0, i], p[0, j]), fontsize=7, xytext=(2, 2), textcoords="offset points")
    for ax, (i, j), label in ((top, (0, 1), "y (m)"), (side, (0, 2), "z (m)")):
        ax.plot(grasp_world[i], grasp_world[j], "k*", ms=12, label="camera at the grasp")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(label)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    top.set_title("top view")
    side.set_title("front view")
    top.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def episode_strip(recording: Path, frames: int = 6, height: int = 120) -> np.ndarray:
    """``frames`` evenly spaced frames of a logged episode side by side (RGB uint8)."""
    import cv2

    with R3DReader(recording) as r:
        idx = np.linspace(0, len(r) - 1, min(frames, len(r))).round().astype(int)
        images = [r.read_rgb(int(i)) for i in idx]
    w = round(images[0].shape[1] * height / images[0].shape[0])
    return np.concatenate([cv2.resize(im, (w, height), interpolation=cv2.INTER_AREA) for im in images], axis=1)


def strips_png(episodes: list[Episode], path: Path) -> Path | None:
    """One success and one failure (whichever exist), a row each."""
    picks = [next((e for e in episodes if e.result.success and e.log), None),
             next((e for e in episodes if not e.result.success and e.log), None)]  # fmt: skip
    rows = [(e, episode_strip(e.log)) for e in picks if e is not None and e.log.exists()]
    if not rows:
        return None
    width = max(s.shape[1] for _, s in rows)
    fig, axes = plt.subplots(len(rows), 1, figsize=(width / 100, 1.6 * len(rows)), squeeze=False)
    for ax, (e, strip) in zip(axes[:, 0], rows, strict=True):
        ax.imshow(strip)
        ax.set_axis_off()
        outcome = "success" if e.result.success else f"failure ({e.result.end_reason})"
        ax.set_title(f"start {e.result.start}: {outcome}, {e.result.steps} steps", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def training_curve_png(history: list[dict], path: Path) -> Path | None:
    if not history:
        return None
    epochs = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.plot(epochs, [h["train_loss"] for h in history], "o-", label="train")
    ax.plot(epochs, [h["val_loss"] for h in history], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalized actions)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(out: Path, summary: dict, episodes: list[Episode], grasp_world: np.ndarray,
                 history: list[dict]) -> Path:  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    paths = camera_paths_png(episodes, grasp_world, out / "camera_paths.png",
                             f"{summary['task']}: {summary['successes']}/{summary['starts']} successes")  # fmt: skip
    strips = strips_png(episodes, out / "episodes_strip.png")
    curve = training_curve_png(history, out / "training_curve.png")
    seconds = ", ".join(f"{k} {v:.0f} s" for k, v in summary.get("seconds", {}).items())
    lines = [
        f"# Dobb-E on the simulated home: {summary['task']}",
        "",
        f"- demonstrations: {summary.get('demos', '?')} (simulated Stick, 5x5 grid), encoder: {summary.get('encoder')}",
        f"- evaluated on: {summary.get('evaluated_on')} from {summary['starts']} starts off the demo grid",
        f"- **success: {summary['successes']}/{summary['starts']} ({100 * summary['success_rate']:.0f} %)**",
        f"- stage times: {seconds}" if seconds else "",
        "",
        table(episodes),
        "",
        f"![camera paths]({paths.name})",
    ]
    if strips:
        outcomes = {e.result.success for e in episodes if e.log}  # what strips_png could draw
        caption = "one success and one failure"
        if outcomes == {True}:
            caption = "a success (no episode failed)"
        elif outcomes == {False}:
            caption = "a failure (no episode succeeded)"
        lines += ["", f"![{caption}]({strips.name})"]

    if curve:
        lines += ["", f"![training curve]({curve.name})"]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
