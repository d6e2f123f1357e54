"""``stick-data check`` flags suspicious demos (one deliberately bad simulated demo of each kind) and
``--quarantine`` moves them aside, where a rerun of ``convert`` leaves them."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from stick_data_sim import ENV, HOME, TASK

from stick_data import cli, suspects
from stick_data import trajectory as layout
from stick_data.quarantine import QUARANTINE_DIR, REASONS
from stick_data.trajectory import Trajectory, find_trajectories
from stick_data.video import H264Writer, read_video


def run(*argv: str) -> int:
    return cli.main(list(argv))


def rewrite(folder: Path, rgb: np.ndarray | None = None, depth: np.ndarray | None = None,
            rel: np.ndarray | None = None, gripper: np.ndarray | None = None) -> None:  # fmt: skip
    """Replace some of a trajectory's streams, keeping the folder consistent (frame counts, record)."""
    t = Trajectory(folder)
    rel0, gripper0 = t.labels()
    rel, gripper = rel0 if rel is None else rel, gripper0 if gripper is None else gripper
    if rgb is not None:
        with H264Writer(folder / layout.VIDEO, 256, 256, 30) as video:
            for f in rgb:
                video.write(np.ascontiguousarray(f))
    if depth is not None:
        layout.write_planes(folder / layout.DEPTH, depth.astype(np.float32))
    (folder / layout.CONFIDENCE).unlink(missing_ok=True)
    (folder / layout.LABELS).write_text(layout.labels_to_json(rel, gripper))
    info = json.loads((folder / layout.COMPLETED).read_text())
    info["frames"] = len(rel)
    (folder / layout.COMPLETED).write_text(json.dumps(info))


def jump(folder: Path) -> None:  # the phone lost tracking and came back 30 cm off
    rel, _ = Trajectory(folder).labels()
    rel[60:, 0, 3] += 0.3
    rewrite(folder, rel=rel)


def open_gripper(folder: Path) -> None:  # the fingers never closed on the handle
    _, gripper = Trajectory(folder).labels()
    rewrite(folder, gripper=np.maximum(gripper, 0.9))


def short(folder: Path) -> None:  # stopped after two thirds of a second, before the grasp
    t = Trajectory(folder)
    rel, gripper = t.labels()
    rewrite(folder, rgb=read_video(t.video_path())[:20], depth=t.depth()[:20], rel=rel[:20], gripper=gripper[:20])


def slow(folder: Path) -> None:  # the same motion four times as slowly: four times as long as the others
    t = Trajectory(folder)
    rel, gripper = t.labels()
    rewrite(folder, rgb=np.repeat(read_video(t.video_path()), 4, 0), depth=np.repeat(t.depth(), 4, 0),
            rel=np.repeat(rel, 4, 0), gripper=np.repeat(gripper, 4))  # fmt: skip


def holes(folder: Path) -> None:  # sunlight: the LiDAR sees little
    depth = Trajectory(folder).depth().copy()
    depth[np.random.default_rng(0).random(depth.shape) < 0.8] = np.nan
    rewrite(folder, depth=depth)


def frozen(folder: Path) -> None:  # the camera feed stalled for 1.3 s while the Stick moved on
    frames = read_video(Trajectory(folder).video_path())
    frames[40:80] = frames[40]
    rewrite(folder, rgb=frames)


def elsewhere(folder: Path) -> None:  # a demo of another scene slipped in: its first frame looks like no other
    rewrite(folder, rgb=255 - read_video(Trajectory(folder).video_path()))


def farther(folder: Path) -> None:  # started 60 cm further back than every other demo
    rewrite(folder, depth=Trajectory(folder).depth() + 0.6)


# name: (damage, the reasons check must give, in order)
BAD = {"jump": (jump, ["pose jump of 0.30 m between frames 59 and 60"]),
       "open_gripper": (open_gripper, ["gripper never closes on a grasping task"]),
       "short": (short, ["gripper never closes", "too short: 0.67 s (20 frames)"]),  # cut before the grasp
       "slow": (slow, ["too long"]),
       "holes": (holes, ["depth mostly invalid: 20% of the pixels"]),
       "frozen": (frozen, ["frozen video: frames 3"]),  # 37-39 hardly moved: the same picture as 40 already
       "elsewhere": (elsewhere, ["starts far from the others: its first frame differs"]),
       "farther": (farther, ["starts far from the others: "])}  # fmt: skip


@pytest.fixture(scope="module")
def flawed(sim_dataset, tmp_path_factory) -> Path:
    """The sim training demos, two good copies of them, and one bad demo of each kind, in one group."""
    root = tmp_path_factory.mktemp("flawed") / "ds"
    env = root / TASK / HOME / ENV
    shutil.copytree(sim_dataset / TASK / HOME / ENV, env)
    for i, name in enumerate(["good_a", "good_b", *BAD]):
        shutil.copytree(env / f"drawer_open_00{i % 2}", env / name)
        if name in BAD:
            BAD[name][0](env / name)
    return root


def check_json(capsys, root: Path, *flags: str) -> tuple[int, dict]:
    code = run("check", str(root), "--json", *flags)
    return code, json.loads(capsys.readouterr().out)


def test_each_bad_demo_is_flagged_with_its_reason_and_only_it(flawed, capsys):
    code, result = check_json(capsys, flawed)
    assert code == 0 and result["bad"] == []  # every folder meets the contract: suspicion is not failure
    found = {Path(t["folder"]).name: t["suspicions"] for t in result["suspicious"]}
    assert sorted(found) == sorted(BAD)
    for name, (_, reasons) in BAD.items():
        assert len(found[name]) == len(reasons), (name, found[name])
        assert all(got.startswith(want) for got, want in zip(found[name], reasons, strict=True)), (name, found[name])
    assert "-79 (" in found["frozen"][0]  # the last frozen frame
    # the distances depend on how the phone sees the scene; the farther demo must read well beyond the others
    far, others = map(float, re.fullmatch(r"starts far from the others: ([\d.]+) m from the scene, the others "
                                          r"([\d.]+) m", found["farther"][0]).groups())  # fmt: skip
    assert far - others > 0.3, found["farther"]
    assert sorted(Path(f).name for f in result["good"]) == ["drawer_open_000", "drawer_open_001", "good_a", "good_b"]
    assert run("check", str(flawed), "--strict") == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"{4 + len(BAD)} trajectories: 4 good, 0 bad, {len(BAD)} suspicious"
    assert f"SUSPECT {TASK}/{HOME}/{ENV}/jump: pose jump of 0.30 m between frames 59 and 60 (tracking lost?)" in lines


def test_quick_check_skips_the_checks_that_decode_every_frame(flawed, capsys):
    _, result = check_json(capsys, flawed, "--quick")
    found = {Path(t["folder"]).name for t in result["suspicious"]}
    assert found == set(BAD) - {"frozen"}


def test_quarantine_moves_them_aside_and_convert_does_not_bring_them_back(sim_dataset, tmp_path, capsys):
    root = tmp_path / "ds"
    shutil.copytree(sim_dataset, root)
    bad = root / TASK / HOME / ENV / "drawer_open_000"
    open_gripper(bad)
    before = {p.name: p.read_bytes() for p in bad.iterdir()}
    assert run("check", str(root), "--quarantine") == 0
    out = capsys.readouterr().out
    assert f"quarantined {TASK}/{HOME}/{ENV}/drawer_open_000" in out and "1 trajectories moved" in out
    moved = root / QUARANTINE_DIR / TASK / HOME / ENV / "drawer_open_000"
    assert not bad.exists() and {p.name: p.read_bytes() for p in moved.iterdir() if p.name != REASONS} == before
    assert "gripper never closes" in json.loads((moved / REASONS).read_text())["reasons"][0]
    assert [t.folder.name for t in find_trajectories(root)] == ["drawer_open_001", "drawer_open_000"]  # 001, val 000
    assert run("check", str(root)) == 0 and "2 good, 0 bad, 0 suspicious" in capsys.readouterr().out

    recordings = sorted((sim_dataset.parent / "train").glob("*.r3d"))
    assert run("convert", *map(str, recordings), "--out", str(root), "--task", TASK, "--home", HOME, "--env", ENV,
               "--gripper-from-metadata", "--json", "--quiet") == 0  # fmt: skip
    results = {Path(r["source"]).stem: r for r in map(json.loads, capsys.readouterr().out.splitlines())}
    assert results["drawer_open_000"]["status"] == "skipped" and "quarantined" in results["drawer_open_000"]["message"]
    assert results["drawer_open_001"]["message"] == "already converted"
    assert not bad.exists() and moved.is_dir()
    # even --overwrite leaves it out: the quarantine is the user's decision
    assert run("convert", str(recordings[0]), "--out", str(root), "--task", TASK, "--home", HOME, "--env", ENV,
               "--gripper-from-metadata", "--overwrite", "--quiet") == 0  # fmt: skip
    assert not bad.exists()


def test_quarantine_keeps_an_earlier_quarantined_copy(sim_dataset, tmp_path, capsys):
    root = tmp_path / "ds"
    shutil.copytree(sim_dataset, root)
    folder = root / TASK / HOME / ENV / "drawer_open_001"
    holes(folder)
    assert run("check", str(root), "--quarantine") == 0
    shutil.copytree(sim_dataset / TASK / HOME / ENV / "drawer_open_001", folder)
    holes(folder)
    assert run("check", str(root), "--quarantine") == 0
    kept = sorted(p.name for p in (root / QUARANTINE_DIR / TASK / HOME / ENV).iterdir())
    assert kept == ["drawer_open_001", "drawer_open_001.1"]  # nothing is ever deleted


def test_grasping_tasks_are_told_by_their_names():
    assert suspects.is_grasping_task("Drawer_Opening") and suspects.is_grasping_task("pick_place")
    assert suspects.is_grasping_task("Door_Opening") and suspects.is_grasping_task("Bag_Pick_Up")
    assert suspects.is_grasping_task("switch_press") is False and suspects.is_grasping_task("drawer_close") is False
    assert suspects.is_grasping_task("Light_Switch") is False and suspects.is_grasping_task("Wave") is None
