"""``stick-data export-lerobot`` writes LeRobot v3.0 as LeRobot lays it out (checked with pyarrow and PyAV
only), and ``stick-data import`` reads it back into the same trajectories."""

from __future__ import annotations

import json
import math
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from stick_data_sim import HOME, TASK

from stick_data import cli, lerobot, pose
from stick_data.export_lerobot import ExportOptions, export_dataset
from stick_data.trajectory import Trajectory, find_trajectories
from stick_data.video import read_video

STATS_KEYS = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
VIDEO_KEYS = ("observation.images.wrist", "observation.images.depth")


@pytest.fixture(scope="module")
def exported(sim_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lerobot")
    assert cli.main(["export-lerobot", str(sim_dataset), "--out", str(out), "--repo-id", "me/stick", "--quiet"]) == 0
    return out / "me" / "stick"


@pytest.fixture(scope="module")
def meta(exported):
    info = json.loads((exported / "meta/info.json").read_text())
    episodes = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet")
    return info, episodes.to_pylist(), episodes.schema


def trajectories_in_export_order(root: Path) -> list[Trajectory]:
    return sorted(find_trajectories(root), key=lambda t: (t.key(root).val, str(t.folder)))


def test_info_json(exported, meta, sim_dataset):
    info, episodes, _ = meta
    assert info["codebase_version"] == "v3.0" and info["fps"] == 30
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert info["chunks_size"] == 1000 and info["splits"] == {"train": "0:2", "val": "2:3"}
    lengths = [len(t.labels()[1]) for t in trajectories_in_export_order(sim_dataset)]
    assert info["total_episodes"] == 3 and info["total_frames"] == sum(lengths) and info["total_tasks"] == 1
    assert info["stick/action_steps"] == 1  # the export's --action-steps (its default)
    ft = info["features"]
    assert ft["observation.state"] == {
        "dtype": "float32",
        "shape": [7],
        "names": ["x", "y", "z", "qx", "qy", "qz", "qw"],
    }
    assert ft["action"]["shape"] == [7] and ft["action"]["names"][-1] == "gripper"
    assert ft["timestamp"]["dtype"] == "float32"
    assert all(ft[k]["dtype"] == "int64" for k in ("frame_index", "episode_index", "index", "task_index"))
    wrist, depth = ft["observation.images.wrist"], ft["observation.images.depth"]
    assert wrist["shape"] == [256, 256, 3] and depth["shape"] == [192, 256, 1]
    assert wrist["info"]["video.codec"] == "h264" and wrist["info"]["video.pix_fmt"] == "yuv420p"
    assert not wrist["info"]["is_depth_map"] and wrist["info"]["has_audio"] is False
    d = depth["info"]
    assert (d["video.codec"], d["video.pix_fmt"], d["is_depth_map"], d["video.is_depth_map"]) == (
        "hevc",
        "gray12le",
        True,
        True,
    )
    assert (d["video.depth_min"], d["video.depth_max"], d["video.shift"], d["video.use_log"]) == (0.01, 10.0, 3.5, True)
    assert d["depth_unit"] == "m" and d["video.fps"] == 30 and (d["video.height"], d["video.width"]) == (192, 256)
    # the info block says what the file holds
    for key in VIDEO_KEYS:
        with av.open(str(exported / info["video_path"].format(video_key=key, chunk_index=0, file_index=0))) as c:
            s = c.streams.video[0]
            assert (s.codec.canonical_name, s.pix_fmt, s.width, s.height) == (
                ft[key]["info"]["video.codec"],
                ft[key]["info"]["video.pix_fmt"],
                ft[key]["shape"][1],
                ft[key]["shape"][0],
            )


def test_tasks_parquet(exported):
    t = pq.read_table(exported / "meta/tasks.parquet")
    assert t.column("task").to_pylist() == ["Drawer Opening"] and t.column("task_index").to_pylist() == [0]
    assert json.loads(t.schema.metadata[b"pandas"])["index_columns"] == ["task"]  # pandas reads it indexed by task


def test_episodes_parquet(meta, sim_dataset):
    info, episodes, schema = meta
    lengths = [len(t.labels()[1]) for t in trajectories_in_export_order(sim_dataset)]
    assert [e["episode_index"] for e in episodes] == [0, 1, 2]
    assert [e["length"] for e in episodes] == lengths
    assert all(e["tasks"] == ["Drawer Opening"] for e in episodes)
    assert [e["dataset_from_index"] for e in episodes] == [0, lengths[0], lengths[0] + lengths[1]]
    assert [e["dataset_to_index"] for e in episodes] == list(np.cumsum(lengths))
    for key in VIDEO_KEYS:  # several episodes in one video file, back to back
        assert {(e[f"videos/{key}/chunk_index"], e[f"videos/{key}/file_index"]) for e in episodes} == {(0, 0)}
        starts = [e[f"videos/{key}/from_timestamp"] for e in episodes]
        assert starts == pytest.approx([0, lengths[0] / 30, (lengths[0] + lengths[1]) / 30])
        assert [e[f"videos/{key}/to_timestamp"] for e in episodes] == pytest.approx(list(np.cumsum(lengths) / 30))
    assert schema.field("episode_index").type == pa.int64() and schema.field("tasks").type == pa.list_(pa.string())
    features = [k for k in info["features"]]
    for feature in features:
        assert {c.split("/")[-1] for c in schema.names if c.startswith(f"stats/{feature}/")} == STATS_KEYS, feature
    e = episodes[0]
    assert np.array(e["stats/observation.images.wrist/mean"]).shape == (3, 1, 1)
    assert np.array(e["stats/observation.images.depth/q50"]).shape == (1, 1, 1)
    assert e["stats/action/count"] == [lengths[0]] and len(e["stats/action/q99"]) == 7
    q = [np.array(e[f"stats/observation.state/{k}"]) for k in ("min", "q01", "q10", "q50", "q90", "q99", "max")]
    assert all((a <= b + 1e-7).all() for a, b in zip(q, q[1:], strict=False))  # quantiles are ordered
    rgb_mean = np.array(e["stats/observation.images.wrist/mean"]).ravel()
    assert ((0 < rgb_mean) & (rgb_mean < 1)).all()  # RGB statistics in [0, 1], as LeRobot normalises them


def test_data_parquet_holds_the_labels(exported, meta, sim_dataset):
    info, episodes, _ = meta
    table = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    s = table.schema
    assert s.field("observation.state").type == pa.list_(pa.float32(), 7)
    assert s.field("action").type == pa.list_(pa.float32(), 7)
    assert s.field("timestamp").type == pa.float32()
    assert all(s.field(k).type == pa.int64() for k in ("frame_index", "episode_index", "index", "task_index"))
    assert "observation.images.wrist" not in s.names  # videos live in the mp4 files
    assert table.column("index").to_pylist() == list(range(info["total_frames"]))
    for e, t in zip(episodes, trajectories_in_export_order(sim_dataset), strict=True):
        rows = table.slice(e["dataset_from_index"], e["length"]).to_pydict()
        assert set(rows["episode_index"]) == {e["episode_index"]}
        assert rows["frame_index"] == list(range(e["length"]))
        np.testing.assert_allclose(rows["timestamp"], np.arange(e["length"]) / 30, atol=1e-6)
        rel, gripper = t.labels()
        xyz, quats = pose.matrix_to_xyz_quat(rel)
        np.testing.assert_allclose(np.array(rows["observation.state"]), np.concatenate([xyz, quats], 1), atol=1e-6)
        np.testing.assert_allclose(rows["observation.gripper"], gripper, atol=1e-6)
        actions = np.array(rows["action"])
        np.testing.assert_allclose(actions[:-1], pose.relative_actions(rel, gripper, 1), atol=1e-6)
        np.testing.assert_allclose(actions[-1], [0, 0, 0, 0, 0, 0, gripper[-1]], atol=1e-6)  # the last frame holds


def test_stats_json_aggregates_the_episodes(exported, meta):
    stats = json.loads((exported / "meta/stats.json").read_text())
    _, episodes, _ = meta
    a = stats["action"]
    assert set(a) == STATS_KEYS and a["count"] == [sum(e["length"] for e in episodes)]
    every = np.array(pq.read_table(exported / "data/chunk-000/file-000.parquet").column("action").to_pylist())
    np.testing.assert_allclose(a["mean"], every.mean(0), atol=1e-6)
    np.testing.assert_allclose(a["std"], every.std(0), atol=1e-6)
    np.testing.assert_allclose(a["min"], every.min(0)) and np.testing.assert_allclose(a["max"], every.max(0))
    assert np.array(stats["observation.images.wrist"]["std"]).shape == (3, 1, 1)


def decode_at(path: Path, timestamp: float, depth: bool) -> np.ndarray:
    """The frame whose presentation time is ``timestamp`` (LeRobot's tolerance 1e-4 s), after a seek."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        c.seek(int(max(0.0, timestamp - 0.2) / s.time_base), stream=s, backward=True)
        for f in c.decode(s):
            t = float(f.pts * f.time_base)
            if abs(t - timestamp) < 1e-4:
                return f.to_ndarray(format="gray12le") if depth else f.to_ndarray(format="rgb24")
            assert t < timestamp, f"no frame at {timestamp}"
    raise AssertionError(f"no frame at {timestamp}")


@pytest.mark.parametrize("episode", [1, 2])
def test_video_frame_at_from_timestamp_plus_i_over_fps_is_frame_i(exported, meta, sim_dataset, episode):
    info, episodes, _ = meta
    e = episodes[episode]
    t = trajectories_in_export_order(sim_dataset)[episode]
    frames, depth = read_video(t.video_path()), t.depth()
    quantizer = lerobot.DepthQuantizer()
    for i in (0, 7, e["length"] - 1):
        ts = e["videos/observation.images.wrist/from_timestamp"] + i / info["fps"]
        rgb = decode_at(exported / "videos/observation.images.wrist/chunk-000/file-000.mp4", ts, depth=False)
        err = np.abs(rgb.astype(int) - frames[i]).mean()
        others = [np.abs(rgb.astype(int) - frames[j]).mean() for j in (i - 8, i + 8) if 0 <= j < len(frames)]
        assert err < 6 and all(err < o for o in others), (i, err, others)  # that frame, not a neighbour
        ts = e["videos/observation.images.depth/from_timestamp"] + i / info["fps"]
        codes = decode_at(exported / "videos/observation.images.depth/chunk-000/file-000.mp4", ts, depth=True)
        np.testing.assert_array_equal(codes, quantizer.quantize(depth[i]))  # lossless HEVC: the exact codes


def episode_frame_times(exported: Path, info: dict, episodes: list[dict]) -> dict[str, list[np.ndarray]]:
    """Per video key and episode: the file time LeRobot asks for at each frame, ``from_timestamp`` plus
    the parquet ``timestamp`` (float32, as LeRobot reads it)."""
    table = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    out = {}
    for key in VIDEO_KEYS:
        out[key] = []
        for e in episodes:
            ts = table.slice(e["dataset_from_index"], e["length"]).column("timestamp").to_numpy()
            out[key].append(e[f"videos/{key}/from_timestamp"] + ts.astype(np.float64))
    return out


def test_every_decoded_frame_time_is_its_parquet_timestamp(exported, meta):
    info, episodes, _ = meta
    wanted = episode_frame_times(exported, info, episodes)
    for key in VIDEO_KEYS:
        path = exported / info["video_path"].format(video_key=key, chunk_index=0, file_index=0)
        with av.open(str(path)) as c:
            decoded = np.array([float(f.pts * f.time_base) for f in c.decode(video=0)])
        expected = np.concatenate(wanted[key])
        assert len(decoded) == len(expected), key  # no frame dropped or duplicated by the encoder
        np.testing.assert_allclose(decoded, expected, rtol=0, atol=1e-4, err_msg=key)


def lerobot_pyav_query(path: Path, timestamp: float) -> float:
    """The frame time LeRobot 0.4.4's ``pyav`` backend returns for a query (torchvision's VideoReader):
    seek to the keyframe before the time, decode until a frame at or after it, take the closest."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        c.seek(int(round(timestamp / s.time_base)), backward=True, any_frame=False, stream=s)
        loaded = []
        for f in c.decode(video=0):
            loaded.append(float(f.pts * f.time_base))
            if loaded[-1] >= timestamp:
                break
    return min(loaded, key=lambda t: abs(t - timestamp))


def test_lerobots_pyav_seek_finds_every_frame_within_its_tolerance(exported, meta):
    info, episodes, _ = meta
    for key, per_episode in episode_frame_times(exported, info, episodes).items():
        path = exported / info["video_path"].format(video_key=key, chunk_index=0, file_index=0)
        for e, times in zip(episodes, per_episode, strict=True):
            missed = [i for i, t in enumerate(times) if abs(lerobot_pyav_query(path, t) - t) >= 1e-4]
            assert not missed, (key, e["episode_index"], missed)  # LeRobot's tolerance_s is 1e-4 s


def test_depth_quantisation_error_is_within_half_a_step():
    q = lerobot.DepthQuantizer()
    d = np.linspace(0.02, 9.9, 5000, dtype=np.float32)
    back = q.dequantize(q.quantize(d))
    half_step = 0.5 * (math.log(10 + 3.5) - math.log(0.01 + 3.5)) / 4095
    assert np.all(np.abs(back - d) <= (d + 3.5) * half_step * 1.001 + 1e-6)
    invalid = np.array([np.nan, np.inf, 0.0, -1.0], np.float32)
    assert (q.quantize(invalid) == 0).all() and (q.dequantize(q.quantize(invalid)) == 0).all()


def test_15_fps_takes_every_other_frame(sim_dataset, tmp_path):
    result = export_dataset(sim_dataset, ExportOptions(out=tmp_path / "lr15", fps=15), progress=False)
    info = json.loads((result.path / "meta/info.json").read_text())
    t = trajectories_in_export_order(sim_dataset)[0]
    rel, gripper = t.labels()
    rows = pq.read_table(result.path / "data/chunk-000/file-000.parquet").to_pydict()
    n0 = (len(rel) + 1) // 2
    assert info["fps"] == 15 and rows["episode_index"].count(0) == n0
    np.testing.assert_allclose(np.array(rows["observation.gripper"][:n0]), gripper[::2], atol=1e-6)
    np.testing.assert_allclose(
        np.array(rows["action"][: n0 - 1]), pose.relative_actions(rel[::2], gripper[::2], 1), atol=1e-6
    )


def test_small_file_limit_rolls_over_to_new_files(sim_dataset, tmp_path):
    result = export_dataset(sim_dataset, ExportOptions(out=tmp_path / "lr", video_files_size_mb=1e-6,
                                                       data_files_size_mb=1e-6), progress=False)  # fmt: skip
    episodes = pq.read_table(result.path / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["data/file_index"] for e in episodes] == [0, 1, 2]
    assert [e["videos/observation.images.wrist/file_index"] for e in episodes] == [0, 1, 2]
    assert all(e["videos/observation.images.wrist/from_timestamp"] == 0 for e in episodes)
    for i in range(3):
        assert (result.path / f"videos/observation.images.depth/chunk-000/file-{i:03d}.mp4").is_file()
        assert pq.read_table(result.path / f"data/chunk-000/file-{i:03d}.parquet").num_rows == episodes[i]["length"]


def test_existing_output_is_refused_and_nothing_is_half_written(sim_dataset, tmp_path, capsys):
    (tmp_path / "lr").mkdir()
    assert cli.main(["export-lerobot", str(sim_dataset), "--out", str(tmp_path / "lr"), "--quiet"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert cli.main(["export-lerobot", str(tmp_path / "nothing"), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "no trajectory could be exported" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lr"]  # no temporary left behind


def test_a_broken_trajectory_is_left_out_and_named(sim_dataset, tmp_path, capsys):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(sim_dataset, root)
    broken = root / TASK / HOME / "Env1" / "drawer_open_001"
    (broken / "compressed_np_depth_float32.bin").write_bytes(b"garbage")
    assert cli.main(["export-lerobot", str(root), "--out", str(tmp_path / "lr"), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "2 episodes" in captured.out and f"skipped {broken}: compressed_np_depth_float32.bin" in captured.err
    info = json.loads((tmp_path / "lr" / "meta/info.json").read_text())
    assert info["total_episodes"] == 2 and info["splits"] == {"train": "0:1", "val": "1:2"}


# ---------------------------------------------------------------- the round trip


def test_reimport_gives_the_same_trajectories(exported, sim_dataset, tmp_path):
    back = tmp_path / "back"
    assert cli.main(["import", str(exported), "--out", str(back), "--quiet"]) == 0
    originals = trajectories_in_export_order(sim_dataset)
    again = trajectories_in_export_order(back)
    assert [t.key(back) for t in again] == [t.key(sim_dataset) for t in originals]  # same folders, split kept
    assert [t.key(back).task for t in again] == [TASK] * 3 and {t.key(back).home for t in again} == {HOME}
    for a, b in zip(originals, again, strict=True):
        (ra, ga), (rb, gb) = a.labels(), b.labels()
        np.testing.assert_allclose(rb, ra, atol=1e-6)  # float32 in the parquet
        np.testing.assert_allclose(gb, ga, atol=1e-6)
        da, db = a.depth(), b.depth()
        valid = np.isfinite(da) & (da > 0.01)
        np.testing.assert_array_equal(db > 0, valid)
        half_step = 0.5 * (math.log(13.5) - math.log(3.51)) / 4095
        assert np.all(np.abs(db[valid] - da[valid]) <= (da[valid] + 3.5) * half_step * 1.001 + 1e-6)
        fa, fb = read_video(a.video_path()).astype(float), read_video(b.video_path()).astype(float)
        psnr = 10 * np.log10(255**2 / np.mean((fa - fb) ** 2))
        assert fa.shape == fb.shape and psnr > 30, psnr  # two H.264 generations
        info = b.conversion_info()
        assert info["importer"] == "lerobot" and info["axis_change"] == "landscape" and info["fps"] == 30
    assert cli.main(["check", str(back)]) == 0
