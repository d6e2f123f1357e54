"""``dobbe zero-shot``'s pieces: the points of the homes-scaling curve, the demonstrations each home needs, and
a point's dataset as links into the shared corpus (the first D demonstrations of homes 0..H-1, nothing else)."""

from __future__ import annotations

import pytest

from dobbe.homes import ENV, home_name
from dobbe.scaling import Point, demos_needed, save_rows, scaling_table, subset
from policy import checkpoint
from policy.data import DataConfig, discover
from policy.provenance import of_dataset
from stick_data import trajectory as layout


def test_points_parse_and_the_corpus_records_each_home_for_its_most_demanding_point():
    points = [Point.parse(t) for t in ("1x40", "5x8", "10x4", "20X2", "40x1")]
    assert [p.homes * p.demos_per_home for p in points] == [40] * 5 and points[3].label == "20x2"
    need = demos_needed(points)
    assert need[0] == 40 and need[1] == need[4] == 8 and need[5] == need[9] == 4 and need[19] == 2 and need[39] == 1
    assert sum(need.values()) == 40 + 4 * 8 + 5 * 4 + 10 * 2 + 20 * 1 and 40 not in need
    for bad in ("20", "0x3", "2xtwo"):
        with pytest.raises(ValueError, match="point"):
            Point.parse(bad)


def _corpus(root, task, demos_per_home):
    import json

    for h, demos in enumerate(demos_per_home):
        for i in range(demos):
            t = root / "dataset" / task / home_name(h) / ENV / f"{task}_{i:03d}"
            t.mkdir(parents=True)
            for name in (layout.LABELS, layout.VIDEO, layout.DEPTH):  # what discover() counts as usable
                (t / name).write_text("{}")
            (t / "metadata.json").write_text(json.dumps({"simulator": {"task": task, "home": h}}))
    return root


def test_a_points_dataset_links_the_first_demos_of_its_homes_and_nothing_of_another_point(tmp_path):
    corpus = _corpus(tmp_path / "corpus", "drawer_open", [4, 2, 2, 1])
    out = tmp_path / "point"
    root = subset(corpus, out, "drawer_open", Point(3, 2))
    found = sorted(t.key(root).home + "/" + t.folder.name for t, _ in discover(DataConfig(root=str(root))))
    assert found == ["Home0/drawer_open_000", "Home0/drawer_open_001", "Home1/drawer_open_000",
                     "Home1/drawer_open_001", "Home2/drawer_open_000", "Home2/drawer_open_001"]  # fmt: skip
    assert [h["home"] for h in of_dataset(root)["sim_homes"]] == [0, 1, 2]  # provenance reads through the links
    root = subset(corpus, out, "drawer_open", Point(1, 3))  # the same folder, another point: rebuilt
    found = sorted(t.folder.name for t, _ in discover(DataConfig(root=str(root))))
    assert found == ["drawer_open_000", "drawer_open_001", "drawer_open_002"]
    assert [h["home"] for h in of_dataset(root)["sim_homes"]] == [0]
    with pytest.raises(ValueError, match="needs 2"):
        subset(corpus, out, "drawer_open", Point(4, 2))  # home 3 has one demonstration


def test_the_table_gives_each_point_its_rate_both_intervals_and_costs():
    zero = {"successes": 31, "episodes": 50, "success_rate": 0.62, "wilson95": [0.4818, 0.7399],
            "homes_bootstrap95": [0.4, 0.8]}  # fmt: skip
    row = {"point": "20x2", "demos": 40, "zero_shot": zero, "record_seconds": 612.4, "train_seconds": 420.0,
           "eval_seconds": 180.2}  # fmt: skip
    assert (
        scaling_table([row]).splitlines()[-1]
        == "| 20x2 | 40 | 31/50 = 62 % | [48, 74] | [40, 80] | - | 612 | 420 | 180 |"
    )


def test_each_later_point_is_compared_with_the_first_over_the_homes_both_were_scored_in():
    def row(point: str, per_home: list[int]) -> dict:
        k = sum(per_home)
        zero = {"successes": k, "episodes": 50, "success_rate": k / 50, "wilson95": [0.0, 1.0],
                "homes_bootstrap95": [0.0, 1.0],
                "per_home": {str(1000 + i): {"successes": s, "episodes": 10} for i, s in enumerate(per_home)}}  # fmt: skip
        return {"point": point, "demos": 40, "zero_shot": zero, "record_seconds": 1, "train_seconds": 1,
                "eval_seconds": 1}  # fmt: skip

    first, better, carried = row("1x40", [0, 2, 4, 6, 8]), row("5x8", [1, 3, 5, 7, 9]), row("40x1", [10, 10, 0, 0, 0])
    lines = scaling_table([first, better, carried]).splitlines()
    assert lines[2].split(" | ")[5] == "-"
    assert lines[3].split(" | ")[5] == "+10 [+10, +10]"  # one more success in every home: no spread to resample
    assert lines[4].split(" | ")[5] == "+0 [-64, +64]"  # the same 20/50 from two homes: wide both ways
    other_homes = row("2x20", [1, 3, 5, 7, 9])
    other_homes["zero_shot"]["per_home"] = {"1005": {"successes": 25, "episodes": 50}}
    assert scaling_table([first, other_homes]).splitlines()[3].split(" | ")[5] == "-"


@pytest.mark.slow
def test_zero_shot_records_trains_and_scores_each_point_and_writes_its_table(tmp_path, capsys):
    """The whole command at a toy size: two points from one corpus, each trained and scored in a held-out home."""
    import json

    from dobbe.cli import main as dobbe

    results = tmp_path / "results.md"
    code = dobbe(["zero-shot", "--task", "drawer_open", "--points", "1x2", "2x1", "--eval-homes", "1000",
                  "--episodes", "1", "--corpus", str(tmp_path / "corpus"), "--out", str(tmp_path / "out"),
                  "--train", "train.epochs=1", "--size", "160x120", "--no-shadows", "--workers", "1",
                  "--results", str(results)])  # fmt: skip
    assert code == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"]
    assert [(r["point"], r["demos"]) for r in rows] == [("1x2", 2), ("2x1", 2)]
    assert all(r["zero_shot"]["episodes"] == 1 and r["train_seconds"] > 0 and r["record_seconds"] > 0 for r in rows)
    prov = [
        checkpoint.read(tmp_path / "out" / p / "policy" / "best.pt")["provenance"]["sim_homes"] for p in ("1x2", "2x1")
    ]
    assert [[h["home"] for h in homes] for homes in prov] == [[0], [0, 1]]  # each point taught in its homes only
    assert "| 2x1 | 2 |" in results.read_text()


def test_a_policy_is_reused_only_while_the_corpus_behind_the_links_is_unchanged(tmp_path):
    import os

    from dobbe.experiments import _labels_mtime

    corpus = _corpus(tmp_path / "corpus", "drawer_open", [2])
    root = subset(corpus, tmp_path / "point", "drawer_open", Point(1, 2))
    labels = corpus / "dataset" / "drawer_open" / "Home0" / ENV / "drawer_open_001" / layout.LABELS
    assert _labels_mtime(root) == labels.stat().st_mtime > 0  # read through the links
    os.utime(labels, (labels.stat().st_atime, labels.stat().st_mtime + 100))  # the corpus re-recorded
    assert _labels_mtime(root) == labels.stat().st_mtime


def test_a_point_is_not_scored_in_a_home_its_demonstrations_or_its_encoder_saw(tmp_path):
    from dobbe.scaling import refuse_seen

    def policy_file(name, demos, encoder):
        prov = {"sim_scenes": [], "sim_homes": [{"task": "drawer_open", "home": h} for h in demos]}
        if encoder is not None:
            prov["encoder"] = {"weights": "hpr.pt", "sim_homes": [{"task": "door_open", "home": h} for h in encoder]}
        return checkpoint.save(tmp_path / name, {"provenance": prov})

    refuse_seen(policy_file("clean.pt", [0, 1], [0, 1, 2]), [1000, 1001])
    refuse_seen(policy_file("silent.pt", [0], None), [1000])
    with pytest.raises(ValueError, match=r"leak.pt: held-out home\(s\) \[1001\].*encoder' homes.*not zero-shot"):
        refuse_seen(policy_file("leak.pt", [0], [5, 1001]), [1000, 1001])
    with pytest.raises(ValueError, match=r"\[1000\].*demonstrations' homes"):
        refuse_seen(policy_file("taught.pt", [1000], []), [1000, 1001])


def test_zero_shot_refuses_held_out_homes_among_its_training_homes_before_recording(tmp_path):
    from dobbe.scaling import scaling

    with pytest.raises(ValueError, match=r"held-out home\(s\) \[3\] are among the points' training homes 0..4"):
        scaling("drawer_open", tmp_path / "corpus", tmp_path / "out", [Point(5, 1)], [3, 1000], 1, [])
    assert not (tmp_path / "corpus").exists()  # refused before anything was recorded


def test_rows_of_a_later_run_join_the_file_and_replace_only_their_own_point(tmp_path):
    import json

    path = tmp_path / "rows.json"
    save_rows(path, {"point": "5x24", "zero_shot": 26})
    save_rows(path, {"point": "10x12", "zero_shot": 16})
    assert save_rows(path, {"point": "5x24", "zero_shot": 27}) == [{"point": "10x12", "zero_shot": 16},
                                                                  {"point": "5x24", "zero_shot": 27}]  # fmt: skip
    assert json.loads(path.read_text())[-1] == {"point": "5x24", "zero_shot": 27}
    assert [p.name for p in tmp_path.iterdir()] == ["rows.json"]  # no temporary file left beside it
