"""The converter: exact labels and depth, bad input, atomic/resumable output, parallel == serial."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import make, options, rewrite_zip
from scipy.spatial.transform import Rotation

from stick_data import convert, trajectory, video
from stick_data.trajectory import Trajectory, find_trajectories

P = {"landscape": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float),
     "portrait": np.array([[0, 1, 0], [0, 0, -1], [-1, 0, 0]], float)}  # fmt: skip


def expected_labels(c2w: np.ndarray, orientation: str):
    """Independent computation of HoNY labels with scipy."""
    p = P[orientation]
    r0 = Rotation.from_matrix(c2w[0, :3, :3])
    xyz, quats = [], []
    for t in c2w:
        r_rel = r0.inv() * Rotation.from_matrix(t[:3, :3])
        xyz.append(p @ r0.inv().apply(t[:3, 3] - c2w[0, :3, 3]))
        quats.append(Rotation.from_matrix(p @ r_rel.as_matrix() @ p.T).as_quat())
    return np.array(xyz), np.array(quats)


def folder_bytes(folder: Path, names=(trajectory.LABELS, trajectory.DEPTH, trajectory.CONFIDENCE,
                                      trajectory.VIDEO, trajectory.METADATA, trajectory.COMPLETED)):  # fmt: skip
    return {n: (folder / n).read_bytes() for n in names if (folder / n).exists()}


def tree(root: Path) -> dict[str, dict[str, bytes]]:
    """Every trajectory's files, keyed by path relative to the root (for equality checks)."""
    out = {}
    for t in find_trajectories(root, include_incomplete=True):
        files = folder_bytes(t.folder)
        info = json.loads(files.pop(trajectory.COMPLETED))
        info.pop("source")
        files["info"] = json.dumps(info, sort_keys=True).encode()
        out[str(t.folder.relative_to(root))] = files
    return out


@pytest.mark.parametrize("orientation", ["landscape", "portrait"])
def test_labels_depth_video_are_exact(tmp_path, orientation):
    rec = make(tmp_path / "in" / "demo.r3d", orientation=orientation, seed=4)
    (res,) = convert.convert_batch([rec.path], options(tmp_path / "out"), workers=1, progress=False)
    assert res.status == "converted", res.message
    t = Trajectory(tmp_path / "out/Drawer_Opening/Home1/Env1/demo")
    assert t.completed and res.output == str(t.folder)
    n = len(rec.gripper)

    rel, gripper = t.labels()
    xyz, quats = expected_labels(rec.camera_to_world, orientation)
    raw = json.loads((t.folder / trajectory.LABELS).read_text())
    assert list(raw) == [str(i) for i in range(n)]
    np.testing.assert_allclose([raw[str(i)]["xyz"] for i in range(n)], xyz, atol=1e-12)
    np.testing.assert_allclose([raw[str(i)]["quats"] for i in range(n)], quats, atol=1e-12)
    assert raw["0"]["xyz"] == [0.0, 0.0, 0.0] and raw["0"]["quats"] == [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(gripper, rec.gripper)

    np.testing.assert_array_equal(t.depth(), rec.depth)  # float32, NaN holes kept
    assert t.confidence().shape == (n, 192, 256)
    frames = video.read_video(t.video_path())
    info = video.probe_video(t.video_path())
    assert frames.shape == (n, 256, 256, 3) and info.codec == "h264" and info.fps == pytest.approx(30)
    assert json.loads((t.folder / trajectory.METADATA).read_text())["poses"][0] == pytest.approx(
        list(
            np.concatenate(
                [
                    Rotation.from_matrix(rec.camera_to_world[0, :3, :3]).as_quat(),
                    rec.camera_to_world[0, :3, 3],
                ]
            )
        )
    )
    conv = t.conversion_info()
    assert conv["orientation"] == orientation and conv["gripper_source"] == "metadata" and conv["frames"] == n


def test_same_scene_landscape_and_portrait_give_same_frames(tmp_path):
    land = make(tmp_path / "in/l.r3d", orientation="landscape", seed=6)
    port = make(tmp_path / "in/p.r3d", orientation="portrait", seed=6)
    convert.convert_batch([land.path, port.path], options(tmp_path / "out"), workers=1, progress=False)
    a = Trajectory(tmp_path / "out/Drawer_Opening/Home1/Env1/l")
    b = Trajectory(tmp_path / "out/Drawer_Opening/Home1/Env1/p")
    np.testing.assert_array_equal(a.depth(), b.depth())
    va, vb = (
        video.read_video(a.video_path()).astype(int),
        video.read_video(b.video_path()).astype(int),
    )
    aligned = np.abs(va - vb).mean()  # JPEG + H.264 losses differ between the two layouts
    mirrored = np.abs(va - vb[:, :, ::-1]).mean()  # what a wrong rotation would look like
    assert aligned < 6.0 and mirrored > 3 * aligned


def test_other_depth_size_is_resampled_and_reported(tmp_path):
    rec = make(tmp_path / "in/big.r3d", depth_size=(320, 240))
    (res,) = convert.convert_batch([rec.path], options(tmp_path / "out"), workers=1, progress=False)
    assert res.status == "converted"
    assert any("resampled from 320x240" in w for w in res.warnings)
    d = Trajectory(res.output).depth()
    assert d.shape == (24, 192, 256)
    np.testing.assert_array_equal(d[:, 0, 0], rec.depth[:, 0, 0])  # nearest: corner kept


def test_reconversion_is_byte_identical(tmp_path, landscape_recording):
    convert.convert_batch([landscape_recording.path], options(tmp_path / "a"), workers=1, progress=False)
    convert.convert_batch([landscape_recording.path], options(tmp_path / "b"), workers=1, progress=False)
    assert tree(tmp_path / "a") == tree(tmp_path / "b")


def test_rerun_skips_and_overwrite_redoes(tmp_path, landscape_recording):
    opts = options(tmp_path / "out")
    (first,) = convert.convert_batch([landscape_recording.path], opts, workers=1, progress=False)
    labels = Path(first.output) / trajectory.LABELS
    mtime = labels.stat().st_mtime_ns
    (again,) = convert.convert_batch([landscape_recording.path], opts, workers=1, progress=False)
    assert again.status == "skipped" and labels.stat().st_mtime_ns == mtime
    (forced,) = convert.convert_batch([landscape_recording.path], options(tmp_path / "out", overwrite=True),
                                      workers=1, progress=False)  # fmt: skip
    assert forced.status == "converted" and labels.stat().st_mtime_ns != mtime
    assert [p.name for p in Path(first.output).parent.iterdir()] == ["land"]  # no leftovers


def test_partial_folder_is_redone(tmp_path, landscape_recording):
    opts = options(tmp_path / "out")
    final = convert.output_folder(landscape_recording.path, opts)
    final.mkdir(parents=True)
    (final / trajectory.LABELS).write_text("{}")  # a crashed tool's leftovers, no completed.txt
    stale_tmp = final.parent / f".{final.name}.tmp-deadbeef"
    stale_tmp.mkdir()
    (res,) = convert.convert_batch([landscape_recording.path], opts, workers=1, progress=False)
    assert res.status == "converted" and Trajectory(final).completed
    assert len(Trajectory(final).labels()[1]) == 24
    assert sorted(p.name for p in final.parent.iterdir()) == ["land"]


def test_val_split_and_layout(tmp_path, landscape_recording):
    (res,) = convert.convert_batch([landscape_recording.path], options(tmp_path / "out", val=True),
                                   workers=1, progress=False)  # fmt: skip
    assert res.output.endswith("Drawer_Opening/Home1/Env1_val/land")
    (t,) = find_trajectories(tmp_path / "out")
    key = t.key(tmp_path / "out")
    assert (key.task, key.home, key.env, key.val) == ("Drawer_Opening", "Home1", "Env1", True)


# ---------------------------------------------------------------- bad input


def bad_inputs(tmp: Path, good: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, expected message fragment or '' when it must convert with repairs)."""
    z = zipfile.ZipFile(good)
    jpg = z.read("rgbd/3.jpg")
    raw = good.read_bytes()
    (tmp / "trunc.r3d").write_bytes(raw[: len(raw) * 2 // 3])
    (tmp / "notzip.r3d").write_bytes(b"definitely not a zip file")
    n = len(json.loads(z.read("metadata"))["poses"])
    zero = rewrite_zip(good, tmp / "zero.r3d", drop={f"rgbd/{i}.{e}" for i in range(n) for e in ("jpg", "depth", "conf")},
                       metadata_edit=lambda md: md.update(poses=[], gripper=[]))  # fmt: skip
    bad_depth = np.full((192, 256), np.nan, np.float32)
    bad_depth[:10] = np.inf
    bad_depth[10:20] = -1.0
    import lzfse

    return {
        "truncated": (tmp / "trunc.r3d", "not a readable ZIP"),
        "not a zip": (tmp / "notzip.r3d", "not a readable ZIP"),
        "no metadata": (rewrite_zip(good, tmp / "nometa.r3d", drop={"metadata"}), "no 'metadata'"),
        "invalid metadata": (rewrite_zip(good, tmp / "badmeta.r3d", replace={"metadata": b"[1,2"}), "not JSON"),
        "pose count": (rewrite_zip(good, tmp / "poses.r3d", metadata_edit=lambda md: md.update(
            poses=md["poses"] + md["poses"][:1], gripper=md["gripper"] + [1.0])), "pose count != frame count"),
        "zero frames": (zero, "zero frames"),
        "no gripper": (rewrite_zip(good, tmp / "nogrip.r3d", metadata_edit=lambda md: md.pop("gripper")), "no 'gripper'"),
        "many corrupt jpegs": (rewrite_zip(good, tmp / "jpegs.r3d", replace={f"rgbd/{i}.jpg": jpg[:500] for i in range(5)}),
                               "5/24 RGB frames"),
        "one corrupt jpeg": (rewrite_zip(good, tmp / "onejpeg.r3d", replace={"rgbd/0.jpg": jpg[:500]}), ""),
        "missing frame": (rewrite_zip(good, tmp / "missing.r3d", drop={"rgbd/7.jpg", "rgbd/7.depth", "rgbd/7.conf"}), ""),
        "bad depth values": (rewrite_zip(good, tmp / "nan.r3d", replace={"rgbd/2.depth": lzfse.compress(bad_depth.tobytes())}), ""),
    }  # fmt: skip


def test_every_bad_input_fails_alone_and_leaves_nothing_partial(tmp_path, landscape_recording):
    (tmp_path / "in").mkdir()
    cases = bad_inputs(tmp_path / "in", landscape_recording.path)
    good = make(tmp_path / "in" / "good.r3d", seed=8)
    paths = [good.path] + [p for p, _ in cases.values()] + [tmp_path / "in" / "absent.r3d"]
    results = convert.convert_batch(paths, options(tmp_path / "out"), workers=2, progress=False)
    by_path = {r.source: r for r in results}
    assert by_path[str(good.path)].status == "converted"
    assert by_path[str(tmp_path / "in" / "absent.r3d")].message == "file not found"
    for name, (path, fragment) in cases.items():
        r = by_path[str(path)]
        if fragment:
            assert r.status == "failed" and fragment in r.message, (name, r.message)
            assert "\n" not in r.message
        else:
            assert r.status == "converted", (name, r.message)
    # Nothing half-written: every folder is complete, no temporaries remain.
    env = tmp_path / "out/Drawer_Opening/Home1/Env1"
    names = sorted(p.name for p in env.iterdir())
    assert names == sorted(Path(r.output).name for r in results if r.status == "converted")
    assert all(Trajectory(env / n).completed for n in names)


def test_repairs_are_counted_and_exact(tmp_path, landscape_recording):
    (tmp_path / "in").mkdir()
    cases = bad_inputs(tmp_path / "in", landscape_recording.path)
    paths = [cases[k][0] for k in ("one corrupt jpeg", "missing frame", "bad depth values")]
    r_first, r_missing, r_nan = convert.convert_batch(paths, options(tmp_path / "out"), workers=1, progress=False)
    clean = video.read_video(
        Trajectory(
            convert.convert_batch([landscape_recording.path], options(tmp_path / "clean"), workers=1, progress=False)[
                0
            ].output
        ).video_path()
    )

    frames = video.read_video(Trajectory(r_first.output).video_path())
    assert Trajectory(r_first.output).conversion_info()["bad_rgb_frames"] == [0]
    repeat = np.abs(frames[0].astype(int) - frames[1].astype(int)).mean()  # first good frame used twice
    assert repeat < 0.5 * np.abs(clean[0].astype(int) - clean[1].astype(int)).mean()

    t = Trajectory(r_missing.output)
    info = t.conversion_info()
    assert info["bad_rgb_frames"] == [7] and info["bad_depth_frames"] == [7]
    assert np.isnan(t.depth()[7]).all() and (t.confidence()[7] == 0).all()
    np.testing.assert_array_equal(t.depth()[8], landscape_recording.depth[8])
    assert len(t.labels()[1]) == 24 and video.probe_video(t.video_path()).frames == 24

    d = Trajectory(r_nan.output).depth()[2]
    assert np.isinf(d[:10]).all() and (d[10:20] == -1).all() and np.isnan(d[20:]).all()


def test_duplicate_file_names_do_not_collide(tmp_path):
    a = make(tmp_path / "a" / "demo.r3d", seed=1)
    b = make(tmp_path / "b" / "demo.r3d", seed=2)
    ra, rb = convert.convert_batch([a.path, b.path], options(tmp_path / "out"), workers=1, progress=False)
    assert ra.status == "converted" and rb.status == "failed" and "same output folder" in rb.message


# ---------------------------------------------------------------- batches, shards, CLI


def test_parallel_equals_serial(tmp_path):
    paths = [make(tmp_path / "in" / f"r{i}.r3d", seed=20 + i, orientation="portrait" if i % 2 else "landscape").path
             for i in range(3)]  # fmt: skip
    convert.convert_batch(paths, options(tmp_path / "serial"), workers=1, progress=False)
    convert.convert_batch(paths, options(tmp_path / "parallel"), workers=2, progress=False)
    convert.convert_batch(paths[:1], options(tmp_path / "threads", threads=2), workers=1, progress=False)
    serial, parallel = tree(tmp_path / "serial"), tree(tmp_path / "parallel")
    assert len(serial) == 3 and serial == parallel
    key = "Drawer_Opening/Home1/Env1/r0"
    assert tree(tmp_path / "threads")[key] == serial[key]


def test_shards_partition_the_inputs():
    paths = [Path(f"/d/{c}.r3d") for c in "hgfedcba"]
    shards = [convert.select_shard(paths, (i, 3)) for i in range(3)]
    assert sorted(p for s in shards for p in s) == sorted(paths)
    assert all(set(a).isdisjoint(b) for a in shards for b in shards if a is not b)
    assert convert.select_shard(paths, (1, 3)) == [
        Path("/d/b.r3d"),
        Path("/d/e.r3d"),
        Path("/d/h.r3d"),
    ]


def test_collect_inputs_recurses_and_dedups(tmp_path):
    make(tmp_path / "x" / "y" / "a.r3d", n_frames=2)
    make(tmp_path / "x" / "b.r3d", n_frames=2)
    found = convert.collect_inputs([tmp_path / "x", tmp_path / "x" / "b.r3d"])
    assert [p.name for p in found] == ["b.r3d", "a.r3d"] or [p.name for p in found] == [
        "a.r3d",
        "b.r3d",
    ]
    assert len(found) == 2


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stick_data", *args], capture_output=True, text=True, **kw)


def test_cli_exit_codes_and_summary(tmp_path, landscape_recording):
    common = ["--out", str(tmp_path / "out"), "--task", "T", "--home", "H", "--env", "E", "--quiet"]
    r = _cli("convert", str(landscape_recording.path), *common)
    assert r.returncode == 2 and "--gripper-model" in r.stderr  # no gripper source given
    r = _cli("convert", str(landscape_recording.path), *common, "--gripper-from-metadata")
    assert r.returncode == 0 and "1 converted, 0 skipped, 0 failed" in r.stdout
    (tmp_path / "junk.r3d").write_text("x")
    r = _cli("convert", str(landscape_recording.path), str(tmp_path / "junk.r3d"), *common,
             "--gripper-from-metadata", "--json")  # fmt: skip
    assert r.returncode == 1
    lines = [json.loads(line) for line in r.stdout.splitlines()]
    assert [x["status"] for x in lines] == ["skipped", "failed"]
    assert "0 converted, 1 skipped, 1 failed" in r.stderr and "junk.r3d" in r.stderr
    r = _cli(
        "convert",
        str(landscape_recording.path),
        *common,
        "--gripper-from-metadata",
        "--shard",
        "3/2",
    )
    assert r.returncode == 2 and "0 <= I < N" in r.stderr


def test_kill_and_resume_gives_the_clean_result(tmp_path):
    paths = [make(tmp_path / "in" / f"k{i}.r3d", seed=40 + i, n_frames=60).path for i in range(6)]
    common = [
        "--task",
        "T",
        "--home",
        "H",
        "--env",
        "E",
        "--gripper-from-metadata",
        "--quiet",
        "--workers",
        "1",
    ]
    _cli("convert", *map(str, paths), "--out", str(tmp_path / "clean"), *common, check=True)

    env = tmp_path / "killed" / "T/H/E"
    for delay in (0.6, 1.5):  # kill at different points, twice
        proc = subprocess.Popen([sys.executable, "-m", "stick_data", "convert", *map(str, paths),
                                 "--out", str(tmp_path / "killed"), *common], start_new_session=True)  # fmt: skip
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if env.exists():  # whatever is visible must be complete
            visible = [p for p in env.iterdir() if not p.name.startswith(".")]
            assert all(Trajectory(p).completed for p in visible)
    r = _cli("convert", *map(str, paths), "--out", str(tmp_path / "killed"), *common)
    assert r.returncode == 0
    assert tree(tmp_path / "killed") == tree(tmp_path / "clean")
    assert not [p for p in env.iterdir() if p.name.startswith(".")]  # temporaries cleaned
