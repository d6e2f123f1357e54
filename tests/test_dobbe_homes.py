"""``dobbe homes``: a corpus over numbered homes, resumable after an interruption, never an evaluation home."""

from __future__ import annotations

import json

from dobbe.cli import main as dobbe
from dobbe.homes import record_homes, record_path
from stick_data.trajectory import COMPLETED

SMALL = {"size": (160, 120), "shadows": False, "workers": 1, "progress": False}


def _mtimes(folder):
    return {p: p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_corpus_resumes_skipping_complete_homes_and_redoing_a_half_written_one(tmp_path):
    out = tmp_path / "corpus"
    first = record_homes(out, "drawer_open", [3, 4], 1, **SMALL)
    assert first["done_now"] == [3, 4] and first["skipped"] == [] and first["failed"] == {}
    assert first["demos"] == 2 and first["frames"] > 100
    meta = out / "dataset" / "drawer_open" / "Home4" / "Env1" / "drawer_open_000" / "metadata.json"
    assert json.loads(meta.read_text())["simulator"] == {"task": "drawer_open", "home": 4}
    record = json.loads(record_path(out, 3).read_text())
    assert record["recipe"]["home"] == 3 and record["check"] == "1 trajectories good"

    # Interrupted in home 4: killed while converting (its trajectory unfinished, no home record yet) and with a
    # recording's temporary left behind by a killed writer.
    home3 = _mtimes(out / "dataset" / "drawer_open" / "Home3")
    record_path(out, 4).unlink()
    trajectory = meta.parent
    (trajectory / COMPLETED).unlink()
    stale = out / "recordings" / "home4" / ".drawer_open_001.r3d.tmp99"
    stale.write_bytes(b"half")
    second = record_homes(out, "drawer_open", [3, 4], 1, **SMALL)
    assert second["skipped"] == [3] and second["done_now"] == [4]
    assert json.loads(record_path(out, 4).read_text())["recorded_now"] == 0  # its complete recording was kept
    assert (trajectory / COMPLETED).is_file() and not stale.exists()
    assert _mtimes(out / "dataset" / "drawer_open" / "Home3") == home3  # the complete home untouched

    # More demos per home: the recordings there are kept, the new ones recorded.
    third = record_homes(out, "drawer_open", [3], 2, **SMALL)
    assert third["done_now"] == [3] and json.loads(record_path(out, 3).read_text())["recorded_now"] == 1
    assert sorted(p.name for p in (out / "recordings" / "home3").glob("*.r3d")) == ["drawer_open_000.r3d",
                                                                                    "drawer_open_001.r3d"]  # fmt: skip


def test_a_home_recorded_by_another_simulator_is_recorded_again(tmp_path):
    out = tmp_path / "corpus"
    record_homes(out, "switch_press", [2], 1, **SMALL)
    recipe_file = out / "recordings" / "home2" / "recipe.json"
    recipe = json.loads(recipe_file.read_text())
    recipe_file.write_text(json.dumps({**recipe, "simulator": "older"}))
    record_path(out, 2).unlink()
    again = record_homes(out, "switch_press", [2], 1, **SMALL)
    assert again["done_now"] == [2] and json.loads(record_path(out, 2).read_text())["recorded_now"] == 1


def test_the_command_refuses_evaluation_homes_before_recording(tmp_path, capsys):
    out = tmp_path / "corpus"
    code = dobbe(["homes", "--task", "drawer_open", "--homes", "3", "--demos-per-home", "1", "--first-home", "998",
                  "--out", str(out)])  # fmt: skip
    assert code == 2
    assert "1000 are evaluation homes" in capsys.readouterr().err
    assert not out.exists()


def test_the_command_prints_the_summary_with_time_per_home(tmp_path, capsys):
    out = tmp_path / "corpus"
    code = dobbe(["homes", "--task", "drawer_open", "--homes", "1", "--demos-per-home", "1", "--first-home", "5",
                  "--out", str(out), "--size", "160x120", "--no-shadows", "--workers", "1"])  # fmt: skip
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary["done_now"] == [5] and summary["seconds_per_home"] > 0
    assert "s per home" in lines[-2] and json.loads((out / "summary.json").read_text()) == summary


def test_homes_may_each_take_their_own_number_of_demos(tmp_path):
    out = tmp_path / "corpus"
    summary = record_homes(out, "drawer_open", [5, 6], {5: 2, 6: 1}, **SMALL)
    assert summary["done_now"] == [5, 6] and summary["demos"] == 3 and summary["demos_per_home"] == {"5": 2, "6": 1}
    assert [json.loads(record_path(out, h).read_text())["demos"] for h in (5, 6)] == [2, 1]
