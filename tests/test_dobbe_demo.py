"""A short `dobbe demo` (3 demos, 1 epoch, 2 starts): every stage's output exists and is valid."""

from __future__ import annotations

import json
import subprocess
import sys

import policy
from stick_data.cli import main as stick_data


def test_short_demo_runs_every_stage(tmp_path):
    out = tmp_path / "demo"
    r = subprocess.run([sys.executable, "-m", "dobbe", "demo", "--out", str(out), "--demos", "3", "--epochs", "1",
                        "--starts", "2", "--size", "160x120", "--no-shadows"], capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["task"] == "drawer_open" and summary["demos"] == 3 and summary["starts"] == 2
    assert 0 <= summary["successes"] <= 2 and set(summary["seconds"]) >= {"record", "convert", "policy train"}
    assert stick_data(["check", str(out / "dataset"), "--quick"]) == 0
    assert policy.load(out / "policy" / "best.pt").method == "bc"
    rows = [line for line in r.stdout.splitlines() if line.strip()[:1].isdigit() and ("yes" in line or "no" in line)]
    assert len(rows) == 2
    assert (out / "demo_strip.png").is_file() and (out / "dataset" / "stats.png").is_file()
