"""``dobbe demo`` (what ``make demo`` runs): the whole Dobb-E loop on the simulated home.

1. record 24 demonstrations (+ 4 for validation) of a task with the simulated Stick (5x5 start grid);
2. train the gripper labeler on their ground-truth openings and convert the recordings the way a user
   converts phone recordings (``stick-data convert``, the gripper read from the frames by the model);
3. check the dataset and print its statistics;
4. train the policy with the ``cpu`` fine-tuning config (from the HPR encoder ``runs/hpr/hpr_encoder.pt``
   or ``--encoder-weights`` when there is one, else from scratch; the report says which);
5. run it with ``robot-server`` on the simulated Stretch from the 10 evaluation starts, print a table and
   the success rate, write the report folder (``report.md``, camera paths, frame strips, training curve),
   and print a JSON summary as the last stdout line.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

DEFAULT_ENCODER = Path("runs/hpr/hpr_encoder.pt")


@dataclass
class DemoOptions:
    task: str = "drawer_open"
    demos: int = 24
    val_demos: int = 4
    seed: int = 0
    epochs: int | None = None  # None: the cpu config's
    starts: int = 10
    size: str = "640x480"
    shadows: bool = True
    encoder_weights: Path | None = None  # an HPR export; None: DEFAULT_ENCODER when it exists
    train_overrides: tuple[str, ...] = ()
    eval_seeds: tuple[int, ...] = (0,)  # scene seeds the policy is evaluated on (0: the demos' scene)
    conditions: tuple[str, ...] = ()  # also evaluate on these "another day" cells (dobbe.trials), beside nominal
    episodes: int = 50  # per condition cell

    @property
    def rgb_size(self) -> tuple[int, int]:
        return parse_size(self.size)


def parse_size(size: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``."""
    width, height = (int(v) for v in size.split("x"))
    return width, height


@dataclass
class Stages:
    """Runs named stages, timing each and printing progress lines to stderr."""

    times: dict[str, float] = field(default_factory=dict)

    def run(self, name: str, fn: Callable[[], object]) -> object:
        print(f"== {name}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        result = fn()
        self.times[name] = round(self.times.get(name, 0.0) + time.perf_counter() - t0, 1)
        print(f"== {name}: {self.times[name]:.0f} s", file=sys.stderr, flush=True)
        return result


def _check(code: int, what: str) -> None:
    if code:
        raise RuntimeError(f"{what} failed (exit {code})")


def simulator_fingerprint(task: str) -> str:
    """Hash of what a simulated demo of ``task`` depends on: MuJoCo's version, the sim and hardware sources
    (leaving out the modules of the other task families: editing one task re-records only it), and the pose
    math and file writer the recordings go through (the frames Record3D writes)."""
    import inspect

    import mujoco

    import hardware
    import sim
    from sim import tasks
    from stick_data import pose as stick_pose
    from stick_data import r3d as stick_r3d

    own = Path(inspect.getsourcefile(type(tasks.make(task)))).resolve()
    shared = {"__init__.py", "base.py", own.name}  # of the task modules, the ones this task uses
    h = hashlib.sha1(mujoco.__version__.encode())
    for package in (sim, hardware):
        root = Path(package.__file__).parent
        for f in sorted(root.rglob("*.py")):
            if f.parent.resolve() == own.parent and f.name not in shared:
                continue
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    for module in (stick_pose, stick_r3d):
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()[:16]


RECIPE = "recipe.json"  # beside the recordings: what they were recorded with


def record_demos(out: Path, opts: DemoOptions, stages: Stages) -> list[Path]:
    """The recordings under ``out/recordings``, reused only when they were recorded with the same task, seed,
    size and shadows by the same simulator (else recorded afresh: an old physics must not train a policy)."""
    from sim.cli import main as sim_stick  # first: chooses MuJoCo's GL backend

    n = opts.demos + opts.val_demos
    rec = out / "recordings"
    recipe = {"task": opts.task, "seed": opts.seed, "size": opts.size, "shadows": opts.shadows,
              "simulator": simulator_fingerprint(opts.task)}  # fmt: skip
    recipe_file = rec / f"{opts.task}_{RECIPE}"
    existing = sorted(rec.glob(f"{opts.task}_*.r3d"))
    if existing and (not recipe_file.is_file() or json.loads(recipe_file.read_text()) != recipe):
        print(f"== {rec}: recorded with other settings or another simulator version; recording again",
              file=sys.stderr, flush=True)  # fmt: skip
        for f in existing:
            f.unlink()
        existing = []
    if len(existing) < n:
        cmd = ["record", "--task", opts.task, "--n", str(n), "--seed", str(opts.seed), "--out", str(rec),
               "--size", opts.size] + ([] if opts.shadows else ["--no-shadows"])  # fmt: skip
        rec.mkdir(parents=True, exist_ok=True)
        recipe_file.write_text(json.dumps(recipe, indent=1))  # first: an interrupted recording resumes
        stages.run("record", lambda: _check(sim_stick(cmd), "sim-stick record"))
    return sorted(rec.glob(f"{opts.task}_*.r3d"))[:n]


def build_dataset(out: Path, files: list[Path], opts: DemoOptions, stages: Stages, demos: int | None = None) -> Path:
    """Gripper labeler + conversion of the first ``demos`` training recordings (+ the validation ones)."""
    from stick_data.cli import main as stick_data

    demos = opts.demos if demos is None else demos
    train, val = files[:demos], files[opts.demos : opts.demos + opts.val_demos]
    model = out / "gripper_labeler.pt"
    if not model.exists() or model.stat().st_mtime < max(f.stat().st_mtime for f in files):
        stages.run("gripper labeler", lambda: _check(
            stick_data(["gripper", "train", "--data", *map(str, files[: opts.demos]), "--out", str(model)]),
            "stick-data gripper train"))  # fmt: skip
    dataset = out / ("dataset" if demos == opts.demos else f"dataset_{demos}demos")
    common = ["--out", str(dataset), "--task", opts.task, "--home", "SimHome", "--env", f"Seed{opts.seed}",
              "--gripper-model", str(model)]  # fmt: skip
    stages.run("convert", lambda: _check(stick_data(["convert", *map(str, train), *common])
                                         or stick_data(["convert", *map(str, val), *common, "--val"]),
                                         "stick-data convert"))  # fmt: skip
    stages.run("check + stats", lambda: _check(stick_data(["check", str(dataset)]) or stick_data(["stats", str(dataset)]),
                                               "stick-data check/stats"))  # fmt: skip
    return dataset


def encoder_overrides(opts: DemoOptions) -> tuple[list[str], str]:
    """Fine-tuning overrides for the pretrained encoder (if any) and how the report names the encoder."""
    path = opts.encoder_weights or (DEFAULT_ENCODER if DEFAULT_ENCODER.is_file() else None)
    if path is None:
        return [], "small CNN from scratch (no pretrained encoder found at runs/hpr/hpr_encoder.pt)"
    from policy.loading import read_checkpoint

    keys = read_checkpoint(path)["model"].keys()
    arch = "resnet34" if any(k.endswith("layer3.5.conv1.weight") for k in keys) else "resnet18"
    return [f"model.encoder={arch}", f"model.encoder_weights={Path(path).resolve()}"], f"{arch} from HPR {path}"


def train_policy(dataset: Path, out: Path, overrides: list[str], stages: Stages) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from configs import config_dir
    from policy import train

    with initialize_config_dir(config_dir=str(config_dir("finetune")), version_base=None):
        cfg = compose(config_name="cpu", overrides=[f"data.root={dataset}", f"out_dir={out}", *overrides])
    return stages.run("policy train", lambda: train.run(OmegaConf.to_container(cfg, resolve=True)))


def evaluate_cells(out: Path, opts: DemoOptions) -> dict:
    """The policy on ``opts.conditions`` (``dobbe eval --conditions``), printed as a table; per cell its rate."""
    from .trials import evaluate_conditions, rates, rates_table

    results = evaluate_conditions(out / "policy" / "best.pt", opts.task, list(opts.conditions), seed=opts.seed,
                                  episodes=opts.episodes, out=out / "conditions", rgb_size=opts.rgb_size)  # fmt: skip
    per_cell = rates(results)
    print("\n" + rates_table(per_cell))
    return {cell: r.as_dict() for cell, r in per_cell.items()}


def run(out: Path, opts: DemoOptions) -> dict:
    from .evaluation import evaluate, grasp_camera_position, table
    from .report import write_report

    stages = Stages()
    files = record_demos(out, opts, stages)
    dataset = build_dataset(out, files, opts, stages)
    from sim.cli import main as sim_stick

    sim_stick(["strip", str(files[0]), "--out", str(out / "demo_strip.png")])
    extra, encoder = encoder_overrides(opts)
    overrides = [*extra, *([f"train.epochs={opts.epochs}"] if opts.epochs else []), *opts.train_overrides]
    trained = train_policy(dataset, out / "policy", overrides, stages)
    episodes = stages.run("evaluate (robot-server, simulated Stretch)", lambda: evaluate(
        out / "policy" / "best.pt", opts.task, opts.eval_seeds, opts.starts, out / "robot", rgb_size=opts.rgb_size))  # fmt: skip
    print("\n" + table(episodes))
    successes = sum(e.result.success for e in episodes)
    summary = {"task": opts.task, "demos": opts.demos, "successes": successes, "starts": len(episodes),
               "success_rate": successes / max(1, len(episodes)), "evaluated_on": "simulated Stretch (robot-server)",
               "encoder": encoder, "best_val_loss": trained.get("best_val_loss"), "seconds": stages.times}  # fmt: skip
    grasp = grasp_camera_position(opts.task, opts.eval_seeds[0])
    report = write_report(out / "report", summary, episodes, grasp, trained.get("history", []))
    if opts.conditions:
        summary["conditions"] = stages.run("evaluate under conditions", lambda: evaluate_cells(out, opts))
    print(f"success rate {successes}/{len(episodes)} on the simulated Stretch; stage times: "
          + ", ".join(f"{k} {v:.0f} s" for k, v in stages.times.items()))  # fmt: skip
    print(f"outputs: {out} (dataset/, policy/best.pt, robot/ episode logs, {report.relative_to(out)})")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary), flush=True)
    return summary
