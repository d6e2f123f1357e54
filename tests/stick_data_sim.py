"""Session fixtures for the stick_data export/import/view/check tests: real simulated Stick recordings
(``sim-stick record``), converted once, small (160x120 RGB, two training demos and one validation demo)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from sim import cli as sim_cli
from stick_data.convert import ConvertOptions, convert_batch

TASK, HOME, ENV = "Drawer_Opening", "Home1", "Env1"


def record(out: Path, n: int, seed: int) -> list[Path]:
    assert sim_cli.main(["record", "--task", "drawer_open", "--n", str(n), "--seed", str(seed), "--out", str(out),
                         "--size", "160x120", "--no-shadows", "--workers", "1", "--quiet"]) == 0  # fmt: skip
    return sorted(out.glob("*.r3d"))


def convert(paths: list[Path], root: Path, val: bool = False) -> None:
    options = ConvertOptions(out=root, task=TASK, home=HOME, env=ENV, val=val, gripper_from_metadata=True)
    results = convert_batch(paths, options, workers=1, progress=False)
    assert all(r.status == "converted" for r in results), [r.message for r in results]


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory) -> Path:
    """A HoNY root with Drawer_Opening/Home1/Env1/{drawer_open_000,001} and Env1_val/drawer_open_000;
    the training recordings stay beside it, in ``<root>/../train``."""
    base = tmp_path_factory.mktemp("sim_dataset")
    train = record(base / "train", 2, seed=0)
    val = record(base / "val", 1, seed=1)
    convert(train, base / "ds")
    convert(val, base / "ds", val=True)
    shutil.rmtree(base / "val")
    return base / "ds"
