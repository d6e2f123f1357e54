"""``policy-eval CKPT data.root=ROOT [task=...] [out=DIR]``: offline evaluation on validation data.

Per-axis MSE (normalized, and in metres / radians), gripper accuracy at the checkpoint's
threshold, and a PNG of predicted vs. true actions over one validation trajectory. The policy is
run through ``policy.load`` and ``Policy.act_batch``: the exact path the robot uses.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from torch.utils.data import DataLoader

from stick_data.contract import ACTION_AXES as AXES

from .data import DataConfig, load_splits
from .runtime import Policy, load


@dataclass
class EvalResult:
    samples: int
    mse_normalized: dict[str, float]
    mse_raw: dict[str, float]  # metres^2 / radians^2 / opening^2
    gripper_accuracy: float
    mean_mse_normalized: float
    predict_the_mean_mse_normalized: float


def predictions(policy: Policy, loader: DataLoader) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted raw actions, true raw actions, trajectory index) for every sample."""
    pred, true, traj = [], [], []
    for batch in loader:
        depth = batch["depth"].numpy() if policy.preprocess.use_depth else None
        pred.append(policy.act_batch(batch["rgb"].numpy(), depth))
        true.append(batch["action_raw"].numpy())
        traj.append(batch["trajectory"].numpy())
    return np.concatenate(pred), np.concatenate(true), np.concatenate(traj)


def evaluate(policy: Policy, loader: DataLoader) -> tuple[EvalResult, np.ndarray, np.ndarray, np.ndarray]:
    pred, true, traj = predictions(policy, loader)
    err_raw = (pred - true) ** 2
    norm_pred, norm_true = policy.stats.normalize(pred), policy.stats.normalize(true)
    err_norm = (norm_pred - norm_true) ** 2
    closed_pred = pred[:, 6] < policy.gripper_threshold
    closed_true = true[:, 6] < policy.gripper_threshold
    result = EvalResult(
        samples=len(pred),
        mse_normalized=dict(zip(AXES, err_norm.mean(0).tolist(), strict=True)),
        mse_raw=dict(zip(AXES, err_raw.mean(0).tolist(), strict=True)),
        gripper_accuracy=float(np.mean(closed_pred == closed_true)),
        mean_mse_normalized=float(err_norm.mean()),
        predict_the_mean_mse_normalized=float((norm_true**2).mean()),
    )
    return result, pred, true, traj


def plot_trajectory(pred: np.ndarray, true: np.ndarray, traj: np.ndarray, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = traj == traj[0]
    fig, axes = plt.subplots(len(AXES), 1, figsize=(8, 11), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, AXES, strict=True)):
        ax.plot(true[first, i], label="true", color="black")
        ax.plot(pred[first, i], label="predicted", color="tab:orange")
        ax.set_ylabel(name)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("frame")
    fig.suptitle("predicted vs. true actions, first validation trajectory")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"policy-eval: expected key=value, got {item!r}")
        out[key] = value
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="policy-eval", description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("overrides", nargs="*", help="data.root=ROOT (default: the training root), task=T, out=DIR")
    args = p.parse_args(argv)
    try:
        policy = load(args.checkpoint)
    except ValueError as e:
        print(f"policy-eval: {e}", file=sys.stderr)
        return 2
    o = _overrides(args.overrides)
    d = policy.config["data"]
    cfg = DataConfig(root=o.get("data.root", d["root"]), task=o.get("task", policy.config.get("task")), k=int(d["k"]),
                     val_fraction=float(d["val_fraction"]), seed=int(d["seed"]), cache_dir=d.get("cache_dir"),
                     use_depth=policy.preprocess.use_depth, image_size=policy.preprocess.cache_size)  # fmt: skip
    _, val, _ = load_splits(cfg)
    if val is None or len(val) == 0:
        print("policy-eval: no validation samples (add <Env>_val folders or set data.val_fraction)", file=sys.stderr)
        return 2
    result, pred, true, traj = evaluate(policy, DataLoader(val, batch_size=64, shuffle=False))
    out = Path(o.get("out", args.checkpoint.parent / "eval"))
    plot = plot_trajectory(pred, true, traj, out / "actions.png")
    (out / "eval.json").write_text(json.dumps(asdict(result), indent=1))
    print(f"{result.samples} validation samples: MSE {result.mean_mse_normalized:.4f} normalized "
          f"(predict-the-mean {result.predict_the_mean_mse_normalized:.4f}), gripper accuracy "
          f"{result.gripper_accuracy:.1%}")  # fmt: skip
    for name in AXES:
        print(f"  {name:8s} normalized {result.mse_normalized[name]:.4f}   raw {result.mse_raw[name]:.3e}")
    print(f"plot: {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
