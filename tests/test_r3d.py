"""Record3D reader/writer: round trips, orientation handling, and compatibility with the
original Dobb-E scripts' way of reading files."""

from __future__ import annotations

import json
import zipfile

import cv2
import lzfse
import numpy as np
import pytest
from conftest import make, rewrite_zip

from stick_data import image
from stick_data.r3d import FrameError, R3DError, R3DMetadata, R3DReader


@pytest.mark.parametrize(
    "orientation,depth_size",
    [
        ("landscape", (256, 192)),
        ("portrait", (256, 192)),
        ("landscape", (320, 240)),
        ("portrait", (320, 240)),
    ],
)
def test_round_trip(tmp_path, orientation, depth_size):
    rec = make(tmp_path / "r.r3d", orientation=orientation, depth_size=depth_size, n_frames=10, seed=2)
    with R3DReader(rec.path) as r:
        md = r.metadata
        assert md.orientation == orientation and len(r) == 10
        assert md.rgb_size == (640, 360)
        assert md.depth_shape == (depth_size[1], depth_size[0])
        assert md.fps == 30.0 and md.duration == pytest.approx(10 / 30)
        np.testing.assert_allclose(md.camera_to_world(), rec.camera_to_world, atol=1e-12)
        np.testing.assert_allclose(md.gripper, rec.gripper)
        for i in range(10):
            np.testing.assert_array_equal(r.read_depth(i), rec.depth[i])  # exact, NaN holes included
            assert r.read_confidence(i).shape == md.depth_shape
        assert r.missing == {"jpg": [], "depth": [], "conf": []}
        full = r.read_rgb(3)
        reduced = r.read_rgb(3, target=256)
        assert full.shape == (360, 640, 3) and reduced.shape == (
            360,
            640,
            3,
        )  # 640x360 cannot halve to >= 256


def test_portrait_rgb_and_depth_stay_aligned(tmp_path):
    """The same scene stored landscape and portrait must read back as the same landscape frames."""
    land = make(tmp_path / "l.r3d", orientation="landscape", seed=5, n_frames=3)
    port = make(tmp_path / "p.r3d", orientation="portrait", seed=5, n_frames=3)
    with R3DReader(land.path) as a, R3DReader(port.path) as b:
        assert b.metadata.width == 360 and b.metadata.height == 640  # stored portrait
        np.testing.assert_array_equal(a.read_depth(1), b.read_depth(1))
        diff = np.abs(a.read_rgb(1).astype(int) - b.read_rgb(1).astype(int)).mean()
        assert diff < 3.0  # same content up to JPEG loss
        np.testing.assert_allclose(b.metadata.landscape_intrinsics, a.metadata.intrinsics)


def test_reduced_jpeg_decoding_for_720p(tmp_path):
    rec = make(tmp_path / "hd.r3d", rgb_size=(1280, 720), n_frames=2)
    with R3DReader(rec.path) as r:
        assert image.reduction_factor(1280, 720) == 2
        reduced = r.read_rgb(0, target=256)
        assert reduced.shape == (360, 640, 3)
        full = cv2.resize(r.read_rgb(0), (640, 360), interpolation=cv2.INTER_AREA)
        assert np.abs(reduced.astype(int) - full.astype(int)).mean() < 4.0


def test_original_dobbe_style_reading(tmp_path):
    """The original scripts: zipfile + liblzfse + fixed reshape + K column-major + scalar-last poses."""
    rec = make(tmp_path / "p.r3d", orientation="portrait", n_frames=4, seed=1)
    with zipfile.ZipFile(rec.path) as z:
        md = json.loads(z.read("metadata"))
        assert {"w", "h", "dw", "dh", "fps", "K", "poses", "initPose"} <= set(md)
        k = np.array(md["K"]).reshape(3, 3).T
        assert k[0, 2] == pytest.approx((md["w"] - 1) / 2) and k[2, 2] == 1.0
        depth = np.frombuffer(lzfse.decompress(z.read("rgbd/2.depth")), dtype=np.float32).reshape(256, 192)
        np.testing.assert_array_equal(np.rot90(depth, -1), rec.depth[2])
        img = cv2.imdecode(np.frombuffer(z.read("rgbd/2.jpg"), np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (md["h"], md["w"], 3)
        q = np.array(md["poses"])[:, :4]
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    with zipfile.ZipFile(rec.path) as z:
        assert all(i.compress_type == zipfile.ZIP_STORED for i in z.infolist())


def test_writer_is_atomic(tmp_path):
    from stick_data.r3d import R3DWriter

    target = tmp_path / "x.r3d"
    with pytest.raises(RuntimeError):
        with R3DWriter(target, 64, 48, 16, 12, np.eye(3)) as w:
            w.add_frame(np.zeros((48, 64, 3), np.uint8), np.ones((12, 16), np.float32), np.eye(4))
            raise RuntimeError("crash mid-recording")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "edit,problem",
    [
        (lambda md: md.pop("poses"), "no 'poses'"),
        (lambda md: md.update(w=0), "'w' must be a positive integer"),
        (lambda md: md.update(fps="thirty"), "'fps'"),
        (lambda md: md.update(K=[1, 2, 3]), "'K' must hold 9"),
        (
            lambda md: md.update(poses=md["poses"][:-1], gripper=md["gripper"][:-1]),
            "pose count != frame count",
        ),
        (lambda md: md.update(poses=[]), "zero frames"),
        (lambda md: md["poses"][0].append(1.0), "'poses' is not a numeric array"),
        (lambda md: md.update(poses=[[0.0] * 8] * len(md["poses"])), r"shape \(24, 8\)"),
        (lambda md: md.update(gripper=[2.0] * len(md["poses"])), "gripper"),
        (lambda md: md["poses"][1].__setitem__(0, float("nan")), "NaN"),
    ],
)
def test_invalid_metadata_is_named(tmp_path, landscape_recording, edit, problem):
    bad = rewrite_zip(landscape_recording.path, tmp_path / "bad.r3d", metadata_edit=edit)
    with pytest.raises(R3DError, match=problem) as e:
        R3DReader(bad)
    assert str(bad) in str(e.value)


def test_archive_level_damage(tmp_path, landscape_recording):
    data = landscape_recording.path.read_bytes()
    (tmp_path / "trunc.r3d").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.r3d").write_text("hello")
    for name in ("trunc.r3d", "text.r3d"):
        with pytest.raises(R3DError, match="not a readable ZIP"):
            R3DReader(tmp_path / name)
    with pytest.raises(R3DError, match="no 'metadata'"):
        R3DReader(rewrite_zip(landscape_recording.path, tmp_path / "nometa.r3d", drop={"metadata"}))
    with pytest.raises(R3DError, match="not JSON"):
        R3DReader(rewrite_zip(landscape_recording.path, tmp_path / "j.r3d", replace={"metadata": b"{"}))
    with pytest.raises(R3DError, match="file not found"):
        R3DReader(tmp_path / "absent.r3d")


def test_bad_members_raise_frame_errors(tmp_path, landscape_recording):
    jpg = zipfile.ZipFile(landscape_recording.path).read("rgbd/1.jpg")
    bad = rewrite_zip(
        landscape_recording.path, tmp_path / "b.r3d", drop={"rgbd/4.jpg", "rgbd/5.depth"},
        replace={"rgbd/1.jpg": jpg[: len(jpg) // 2], "rgbd/2.jpg": b"\xff\xd8garbage\xff\xd9",
                 "rgbd/3.depth": b"bvx2nonsense", "rgbd/6.depth": lzfse.compress(b"\0" * 100)},
    )  # fmt: skip
    with R3DReader(bad) as r:
        assert r.missing["jpg"] == [4] and r.missing["depth"] == [5]
        for i, match in [(1, "truncated"), (2, "corrupt"), (4, "missing")]:
            with pytest.raises(FrameError, match=match):
                r.read_rgb(i)
        for i, match in [(3, "LZFSE"), (5, "missing"), (6, "100 bytes")]:
            with pytest.raises(FrameError, match=match):
                r.read_depth(i)
        r.read_rgb(0), r.read_depth(0)  # the rest still reads


def test_metadata_ignores_unknown_keys_and_bad_timestamps(landscape_recording):
    with zipfile.ZipFile(landscape_recording.path) as z:
        raw = json.loads(z.read("metadata"))
    raw["somethingNew"] = {"a": 1}
    raw["frameTimestamps"] = raw["frameTimestamps"][:3]
    md = R3DMetadata.from_json(raw)
    assert md.timestamps is None and md.num_frames == len(raw["poses"])
