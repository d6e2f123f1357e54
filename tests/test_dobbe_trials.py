"""`dobbe eval --conditions`: episodes per cell through the robot server's loop, resumable from the per-episode
results on disk, the same results whether run in one process or several, and a summary with intervals."""

from __future__ import annotations

import hashlib
import json

import pytest
from test_policy_runtime import make_checkpoint

from dobbe.cli import main as dobbe
from dobbe.trials import evaluate_conditions, rates

SIZE = (160, 120)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    # untrained: each episode runs to a stop without success, which is all resuming needs
    return make_checkpoint(tmp_path_factory.mktemp("ckpt") / "best.pt")


def test_a_rerun_skips_the_episodes_on_disk_and_runs_only_the_missing(ckpt, tmp_path, monkeypatch):
    out = tmp_path / "eval"
    first = evaluate_conditions(ckpt, "drawer_open", ["mount"], episodes=2, out=out, rgb_size=SIZE, workers=1,
                                progress=False)  # fmt: skip
    assert [r["index"] for r in first["mount"]] == [0, 1] and [r["start"] for r in first["mount"]] == [0, 1]
    files = sorted((out / "mount").glob("episode_*.json"))
    assert [f.name for f in files] == ["episode_000.json", "episode_001.json"]
    ran = []
    import dobbe.trials as trials

    real = trials.run_episode
    monkeypatch.setattr(trials, "run_episode", lambda job: ran.append(job.index) or real(job))
    again = evaluate_conditions(ckpt, "drawer_open", ["mount"], episodes=3, out=out, rgb_size=SIZE, workers=1,
                                progress=False)  # fmt: skip
    assert ran == [2]  # 0 and 1 were read back
    assert again["mount"][:2] == first["mount"] and again["mount"][2]["index"] == 2
    assert rates(again)["mount"].episodes == 3


def test_results_of_another_checkpoint_are_never_mixed_in(ckpt, tmp_path):
    out = tmp_path / "eval"
    evaluate_conditions(ckpt, "drawer_open", ["nominal"], episodes=1, out=out, rgb_size=SIZE, workers=1, progress=False)
    other = make_checkpoint(tmp_path / "other.pt", seed=1)
    with pytest.raises(ValueError, match="results of another evaluation"):
        evaluate_conditions(other, "drawer_open", ["nominal"], episodes=1, out=out, rgb_size=SIZE, workers=1,
                            progress=False)  # fmt: skip


def test_the_cli_prints_a_table_and_one_json_line_with_wilson_intervals(ckpt, tmp_path, capsys):
    out = tmp_path / "eval"
    code = dobbe(["eval", str(ckpt), "--conditions", "nominal,start_noise@0.5", "--episodes", "2", "--workers", "2",
                  "--size", "160x120", "--out", str(out)])  # fmt: skip
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert set(summary["conditions"]) == {"nominal", "start_noise@0.5"}
    for cell in summary["conditions"].values():
        assert cell["episodes"] == 2 and 0 <= cell["successes"] <= 2
        lo, hi = cell["wilson95"]
        assert 0 <= lo <= cell["success_rate"] <= hi <= 1
    assert any(line.startswith("| start_noise@0.5 | 2 |") for line in lines)
    used = {"backend": "onnx", "precision": "fp32", "precision_report": None,
            "checkpoint_sha256": hashlib.sha256(ckpt.read_bytes()).hexdigest()}  # fmt: skip
    assert summary["policy"] == used and all(c["policy"] == used for c in summary["conditions"].values())
    assert json.loads((out / "run.json").read_text())["cells"] == {"nominal": used, "start_noise@0.5": used}
    assert {json.loads(f.read_text())["backend"] for f in out.glob("*/episode_*.json")} == {"onnx"}
    assert dobbe(["eval", str(ckpt), "--conditions", "sunshine", "--out", str(out)]) == 2


def test_a_resumed_cell_is_never_run_on_another_backend(ckpt, tmp_path, capsys):
    out = tmp_path / "eval"
    run = dict(episodes=0, out=out, rgb_size=SIZE, workers=1, progress=False)
    evaluate_conditions(ckpt, "drawer_open", ["nominal"], backend="torch", **run)  # claims the cell for torch
    recorded = json.loads((out / "run.json").read_text())["cells"]["nominal"]
    assert (recorded["backend"], recorded["precision"]) == ("torch", "fp32")
    with pytest.raises(ValueError, match=r"cell 'nominal' was run with backend torch \(fp32\); this evaluation "
                                         r"would run onnx \(fp32\): resume it with --backend torch"):  # fmt: skip
        evaluate_conditions(ckpt, "drawer_open", ["nominal"], backend="auto", **run)
    results = evaluate_conditions(
        ckpt, "drawer_open", ["nominal", "mount"], backend="onnx", **{**run, "out": out / "b"}
    )
    assert results.policy["mount"]["backend"] == "onnx"  # another cell, another folder: its own backend
    assert rates(results)["mount"].as_dict()["policy"]["backend"] == "onnx"


def test_an_episode_on_disk_from_another_backend_is_refused_even_without_its_record(ckpt, tmp_path, capsys):
    out = tmp_path / "eval"
    (out / "mount").mkdir(parents=True)
    old = {"cell": "mount", "index": 0, "start": 0, "success": False, "steps": 3, "end_reason": "max_steps"}
    (out / "mount" / "episode_000.json").write_text(json.dumps({**old, "backend": "onnx-int8"}))
    with pytest.raises(ValueError, match=r"episode_000.json: cell 'mount' has an episode run with backend onnx-int8; "
                                         r"this evaluation would run torch"):  # fmt: skip
        evaluate_conditions(ckpt, "drawer_open", ["mount"], episodes=1, out=out, rgb_size=SIZE, backend="torch",
                            workers=1, progress=False)  # fmt: skip
    assert not (out / "run.json").exists()  # refused before anything was recorded
    (out / "mount" / "episode_000.json").write_text(json.dumps(old))  # from before backends were recorded
    results = evaluate_conditions(ckpt, "drawer_open", ["mount"], episodes=1, out=out, rgb_size=SIZE, backend="torch",
                                  workers=1, progress=False)  # fmt: skip
    assert results["mount"] == [old] and results.policy["mount"]["backend"] == "torch"
    assert "counted as torch (fp32)" in capsys.readouterr().err


def test_homes_run_each_in_its_own_numbered_home_resumably(ckpt, tmp_path, monkeypatch):
    from dobbe.trials import evaluate_homes

    out = tmp_path / "zero_shot"
    seen = []
    import sim.conditions as conditions

    real = conditions.episode_env
    monkeypatch.setattr(conditions, "episode_env", lambda *a, **k: seen.append(k["home"]) or real(*a, **k))
    first = evaluate_homes(ckpt, "drawer_open", [1000, 1003], episodes=1, out=out, rgb_size=SIZE, workers=1,
                           progress=False)  # fmt: skip
    assert sorted(seen) == [1000, 1003]  # each episode in its home's scene
    assert list(first) == [1000, 1003]
    for home in (1000, 1003):
        (r,) = first[home]["nominal"]
        assert r["index"] == 0 and r["home"] == home
        run = json.loads((out / f"home{home}" / "run.json").read_text())
        assert run["home"] == home and run["seed"] == 0
    again = evaluate_homes(ckpt, "drawer_open", [1000, 1003], episodes=1, out=out, rgb_size=SIZE, workers=1,
                           progress=False)  # fmt: skip
    assert len(seen) == 2 and again == first  # read back, nothing rerun
    mixed = tmp_path / "mixed"  # scene 0's results where home 1000's would go: refused, never counted as its
    evaluate_conditions(ckpt, "drawer_open", ["nominal"], episodes=1, out=mixed / "home1000", rgb_size=SIZE,
                        workers=1, progress=False)  # fmt: skip
    with pytest.raises(ValueError, match="results of another evaluation"):
        evaluate_homes(ckpt, "drawer_open", [1000], episodes=1, out=mixed, rgb_size=SIZE, workers=1, progress=False)


def test_the_cli_evaluates_held_out_homes_with_pooled_and_per_home_intervals(ckpt, tmp_path, capsys):
    from dobbe.cli import parse_homes

    assert parse_homes("1000-1002,1001,7") == [1000, 1001, 1002, 7] and len(parse_homes("eval")) == 20
    with pytest.raises(ValueError, match="neither a home number"):
        parse_homes("10-x")
    code = dobbe(["eval", str(ckpt), "--homes", "1000,1001", "--episodes", "1", "--workers", "1", "--size",
                  "160x120", "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary["homes"] == [1000, 1001]
    nominal = summary["conditions"]["nominal"]
    assert nominal["episodes"] == 2 and set(nominal["per_home"]) == {"1000", "1001"}
    assert sum(h["successes"] for h in nominal["per_home"].values()) == nominal["successes"]
    assert 0 <= nominal["homes_bootstrap95"][0] <= nominal["success_rate"] <= nominal["homes_bootstrap95"][1] <= 1
    assert any(line.startswith("| nominal | 2 |") for line in lines)
    assert dobbe(["eval", str(ckpt), "--homes", "-3"]) == 2
