"""Bounded fuzzing: damaged archives and metadata must never crash the converter or leave
partial output; whatever converts must be internally consistent."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest
from conftest import make, options, rewrite_zip
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stick_data import convert, video
from stick_data.trajectory import Trajectory

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=8,
)
METADATA_KEYS = ["w", "h", "dw", "dh", "fps", "K", "poses", "initPose", "frameTimestamps", "gripper"]


@pytest.fixture(scope="module")
def seed_recording(tmp_path_factory) -> Path:
    return make(tmp_path_factory.mktemp("fuzz") / "seed.r3d", n_frames=10, rgb_size=(320, 180), seed=3).path


def _assert_clean_outcome(result: convert.ConversionResult, out: Path) -> None:
    assert result.status in ("converted", "failed")
    env = out / "Drawer_Opening/Home1/Env1"
    leftovers = [p.name for p in env.iterdir()] if env.exists() else []
    if result.status == "failed":
        assert result.message and "\n" not in result.message
        assert leftovers == []  # nothing half-written
    else:
        t = Trajectory(result.output)
        assert leftovers == [t.folder.name] and t.completed
        n = len(t.labels()[1])
        assert t.depth().shape[0] == n == video.probe_video(t.video_path()).frames


def _convert(path: Path, out: Path) -> None:
    shutil.rmtree(out, ignore_errors=True)
    _assert_clean_outcome(convert.convert_recording(path, options(out, max_bad_frames=0.3)), out)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_byte_level_damage(tmp_path, seed_recording, data):
    raw = bytearray(seed_recording.read_bytes())
    kind = data.draw(st.sampled_from(["truncate", "flip", "zero-run"]))
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "flip":
        for pos in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=20)):
            raw[pos] ^= data.draw(st.integers(1, 255))
    else:
        start = data.draw(st.integers(0, len(raw) - 1))
        end = min(len(raw), start + data.draw(st.integers(1, 4096)))
        raw[start:end] = bytes(end - start)
    bad = tmp_path / "bad.r3d"
    bad.write_bytes(bytes(raw))
    _convert(bad, tmp_path / "out")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    edits=st.lists(
        st.tuples(st.sampled_from(METADATA_KEYS), st.one_of(st.just("<delete>"), json_values)), min_size=1, max_size=3
    ),  # fmt: skip
    drop=st.sets(st.sampled_from([f"rgbd/{i}.{e}" for i in range(10) for e in ("jpg", "depth", "conf")]), max_size=4),
)
def test_metadata_and_member_damage(tmp_path, seed_recording, edits, drop):
    def edit(md: dict) -> None:
        for key, value in edits:
            if value == "<delete>":
                md.pop(key, None)
            else:
                md[key] = value

    bad = rewrite_zip(seed_recording, tmp_path / "bad.r3d", drop=drop, metadata_edit=edit)
    _convert(bad, tmp_path / "out")


def test_fuzz_seed_itself_converts(tmp_path, seed_recording):
    result = convert.convert_recording(seed_recording, options(tmp_path / "out"))
    assert result.status == "converted"
    with zipfile.ZipFile(seed_recording) as z:
        assert len(json.loads(z.read("metadata"))["poses"]) == 10
