"""A simulated recording's scene seed travels into the dataset's metadata and the checkpoint's provenance, and
robot-server's simulated robot uses that scene unless told otherwise (and warns when told another)."""

from __future__ import annotations

import json

import pytest
from test_policy_runtime import make_checkpoint

from policy import checkpoint
from policy.provenance import of_dataset, recorded_scene, sim_scene
from robot_server.robots.sim import make_robot, scene_seed
from sim.cli import main as sim_stick
from stick_data.cli import main as stick_data


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    base = tmp_path_factory.mktemp("seed")
    rec = base / "rec"
    assert sim_stick(["record", "--task", "drawer_open", "--n", "1", "--seed", "2", "--out", str(rec), "--size",
                      "160x120", "--no-shadows", "--workers", "1", "--quiet"]) == 0  # fmt: skip
    out = base / "data"
    assert stick_data(["convert", *map(str, rec.glob("*.r3d")), "--out", str(out), "--task", "drawer_open",
                       "--home", "SimHome", "--env", "Seed2", "--gripper-from-metadata"]) == 0  # fmt: skip
    return out


def with_provenance(path, prov: dict):
    payload = checkpoint.read(make_checkpoint(path))
    payload["provenance"] = prov
    checkpoint.save(path, payload)
    return path


def test_the_dataset_metadata_carries_the_scene_seed(dataset):
    (meta,) = dataset.rglob("metadata.json")
    assert json.loads(meta.read_text())["simulator"] == {"task": "drawer_open", "seed": 2}
    assert of_dataset(dataset)["sim_scenes"] == [{"task": "drawer_open", "seed": 2}]


def test_a_checkpoint_names_its_scene_through_provenance_or_its_dataset(dataset, tmp_path):
    ckpt = with_provenance(tmp_path / "a.pt", of_dataset(dataset))
    assert recorded_scene(ckpt, "drawer_open") == 2 and recorded_scene(ckpt, "door_open") is None
    old = {"config": {"data": {"root": str(dataset)}}}  # no provenance: read through the dataset it names
    assert sim_scene(old) == 2
    mixed = {"provenance": {"sim_scenes": [{"task": "drawer_open", "seed": 1}, {"task": "drawer_open", "seed": 2}]}}
    assert sim_scene(mixed) is None  # several scenes: none is "the" scene
    assert recorded_scene(tmp_path / "missing.pt") is None


def test_robot_server_uses_the_recorded_scene_unless_told_and_warns_when_told_another(dataset, tmp_path, capsys):
    ckpt = str(with_provenance(tmp_path / "b.pt", of_dataset(dataset)))
    cfg = {"policy": ckpt, "task": "drawer_open", "rgb_size": [160, 120]}
    assert scene_seed({**cfg, "seed": None}) == 2 and capsys.readouterr().err == ""
    assert scene_seed({**cfg, "seed": 2}) == 2 and capsys.readouterr().err == ""
    assert scene_seed({**cfg, "seed": 0}) == 0
    err = capsys.readouterr().err
    assert "warning: seed=0" in err and "recorded in scene 2" in err
    setup = make_robot({**cfg, "seed": None, "sim_conditions": "mount"})
    try:
        assert setup.robot.env.task.seed == 2
    finally:
        setup.robot.close()
    assert scene_seed({"policy": None, "task": "drawer_open", "seed": None}) == 0  # remote policy: nothing to read


def _home_dataset(root, task: str, homes: list[int]):
    """A dataset's metadata as `dobbe homes` leaves it (the Stick writes {"task", "home"}; convert copies it)."""
    for h in homes:
        t = root / task / f"Home{h}" / "Env1" / f"{task}_000"
        t.mkdir(parents=True)
        (t / "metadata.json").write_text(json.dumps({"simulator": {"task": task, "home": h}}))
    return root


def test_a_homes_corpus_names_its_homes_through_links_and_lists_of_roots(tmp_path):
    from policy.provenance import sim_homes

    corpus = _home_dataset(tmp_path / "corpus", "drawer_open", [3, 1, 2])
    subset = tmp_path / "subset" / "drawer_open"  # a subset of a corpus, as the homes-scaling runs make it
    subset.mkdir(parents=True)
    (subset / "Home3").symlink_to(corpus / "drawer_open" / "Home3")
    assert of_dataset(corpus)["sim_homes"] == [{"task": "drawer_open", "home": h} for h in (1, 2, 3)]
    assert of_dataset(corpus)["sim_scenes"] == []
    assert of_dataset(tmp_path / "subset")["sim_homes"] == [{"task": "drawer_open", "home": 3}]
    both = of_dataset([str(tmp_path / "subset"), str(_home_dataset(tmp_path / "more", "door_open", [9]))])
    assert both["sim_homes"] == [{"task": "door_open", "home": 9}, {"task": "drawer_open", "home": 3}]
    assert sim_homes({"provenance": both}, "drawer_open") == [3] and sim_homes({"provenance": both}) == [3, 9]
    old = {"config": {"data": {"root": [str(corpus)]}}}  # no provenance: read through the roots it names
    assert sim_homes(old) == [1, 2, 3] and sim_scene(old) is None


def test_robot_server_runs_a_homes_policy_in_one_of_its_homes_unless_told_another(tmp_path, capsys):
    from robot_server.robots.sim import sim_scene as robot_scene

    ckpt = str(with_provenance(tmp_path / "h.pt", of_dataset(_home_dataset(tmp_path / "d", "drawer_open", [4, 5]))))
    cfg = {"policy": ckpt, "task": "drawer_open", "rgb_size": [160, 120], "seed": None}
    assert robot_scene({**cfg, "home": None}) == (0, 4)  # never silently the scene-seed room
    assert "taught in 2 numbered home(s) (4..5); evaluating in home 4" in capsys.readouterr().err
    assert robot_scene({**cfg, "home": 5}) == (0, 5) and capsys.readouterr().err == ""
    assert robot_scene({**cfg, "home": 1000}) == (0, 1000)
    assert "home=1000 is not among the 2 home(s)" in capsys.readouterr().err
    assert robot_scene({**cfg, "home": None, "seed": 3}) == (3, None)  # a scene seed asked for is a scene seed
    setup = make_robot({**cfg, "home": 1001})
    try:
        assert setup.robot.env.task.home.number == 1001
    finally:
        setup.robot.close()
