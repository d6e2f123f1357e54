"""A short `dobbe demo` (3 demos, 1 epoch, 2 starts on the simulated Stretch): every stage's output exists and
is valid."""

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
    from policy import checkpoint

    prov = checkpoint.read(out / "policy" / "best.pt")["provenance"]  # the recordings' scene, through the dataset
    assert prov["sim_scenes"] == [{"task": "drawer_open", "seed": 0}]
    assert summary["evaluated_on"].startswith("simulated Stretch") and "from scratch" in summary["encoder"]
    rows = [line for line in r.stdout.splitlines() if line.startswith("| 0 | ")]
    assert len(rows) == 2  # one per start (seed 0)
    assert (out / "demo_strip.png").is_file() and (out / "dataset" / "stats.png").is_file()
    report = (out / "report" / "report.md").read_text()
    assert "success:" in report and "camera_paths.png" in report and "training_curve.png" in report
    for png in ("camera_paths.png", "episodes_strip.png", "training_curve.png"):
        assert (out / "report" / png).stat().st_size > 1000, png
    logs = sorted((out / "robot" / "seed0").glob("episode_*.r3d"))
    assert len(logs) == 2 and stick_data(["inspect", str(logs[0])]) == 0  # robot episodes read back


def test_results_sections_are_replaced_not_duplicated(tmp_path):
    from dobbe.experiments import append_results, rows_table

    path = tmp_path / "results.md"
    rows = [{"variant": "rgb-d", "successes": 9, "starts": 10, "train_seconds": 150.0}]
    append_results(path, "Ablation: depth", rows_table(rows))
    append_results(path, "Task suite", "| task |")
    append_results(path, "Ablation: depth", rows_table([{**rows[0], "successes": 7}]))
    text = path.read_text()
    assert (
        text.count("## Ablation: depth") == 1
        and "| rgb-d |  | 7/10 = 70 % [40, 89] | 150 |" in text
        and "9/10" not in text
    )
    assert "## Task suite" in text and "cores" in text


def test_recordings_are_reused_only_with_the_same_recipe(tmp_path, monkeypatch):
    """A second run with the same settings records nothing; another seed (or a changed simulator) records
    afresh instead of training on demos of another scene or physics."""
    import sim.cli
    from dobbe import demo

    calls = []

    def fake_record(argv):  # writes the files sim-stick record would write, and nothing else
        calls.append(argv)
        out, n = argv[argv.index("--out") + 1], int(argv[argv.index("--n") + 1])
        for i in range(n):
            (tmp_path / "recordings").mkdir(exist_ok=True)
            (tmp_path / "recordings" / f"drawer_open_{i:03d}.r3d").write_bytes(b"r3d")
        assert out == str(tmp_path / "recordings")
        return 0

    monkeypatch.setattr(sim.cli, "main", fake_record)
    opts = demo.DemoOptions(demos=2, val_demos=1)
    first = demo.record_demos(tmp_path, opts, demo.Stages())
    assert len(first) == 3 and len(calls) == 1
    assert demo.record_demos(tmp_path, opts, demo.Stages()) == first and len(calls) == 1
    demo.record_demos(tmp_path, demo.DemoOptions(demos=2, val_demos=1, seed=1), demo.Stages())
    assert len(calls) == 2 and calls[1][calls[1].index("--seed") + 1] == "1"
    monkeypatch.setattr(demo, "simulator_fingerprint", lambda task: "another physics")
    demo.record_demos(tmp_path, demo.DemoOptions(demos=2, val_demos=1, seed=1), demo.Stages())
    assert len(calls) == 3


def test_the_simulator_fingerprint_follows_the_tasks_own_module_only():
    from dobbe.demo import simulator_fingerprint

    assert simulator_fingerprint("drawer_open") == simulator_fingerprint("drawer_close")  # one module
    assert simulator_fingerprint("drawer_open") != simulator_fingerprint("pick_place")
