"""Record3D ``.r3d`` files: a lazy, validating reader and a writer (formats.md section 1).

A ``.r3d`` is a ZIP with ``metadata`` (JSON) and per frame ``rgbd/{i}.jpg``, ``rgbd/{i}.depth``
(LZFSE float32 metres) and optionally ``rgbd/{i}.conf`` (LZFSE uint8). The reader opens members
one at a time, never the whole archive, and hands out frames already normalised to landscape
(portrait depth rotated 90 degrees clockwise, RGB rotated the same way so pixels stay aligned).
"""

from __future__ import annotations

import json
import math
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import lzfse
import numpy as np

from . import image, pose

_MEMBER = re.compile(r"^rgbd/(\d+)\.(jpg|depth|conf)$")


class R3DError(ValueError):
    """A recording that cannot be used; the message names the file and the problem."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class FrameError(ValueError):
    """One bad member inside an otherwise readable recording."""


@dataclass(frozen=True)
class R3DMetadata:
    """The parts of Record3D's ``metadata`` JSON we use, validated and typed."""

    width: int  # RGB size as stored in the file
    height: int
    depth_width: int  # depth buffer size as stored (``dw``, ``dh``)
    depth_height: int
    fps: float
    intrinsics: np.ndarray  # 3x3 K of the stored RGB frames (pixels)
    poses: np.ndarray  # (N, 7) [qx, qy, qz, qw, tx, ty, tz], camera-to-world, ARKit world frame
    init_pose: np.ndarray | None
    timestamps: np.ndarray | None  # (N,) seconds, when the app wrote them
    gripper: np.ndarray | None  # (N,) in [0, 1]: our extension, ground-truth opening per frame
    raw: dict = field(repr=False)

    @property
    def num_frames(self) -> int:
        return len(self.poses)

    @property
    def orientation(self) -> str:
        return "landscape" if self.width / self.height > 1 else "portrait"

    @property
    def portrait(self) -> bool:
        return self.orientation == "portrait"

    @property
    def rgb_size(self) -> tuple[int, int]:
        """(width, height) of RGB frames after the orientation fix (always landscape)."""
        return (self.height, self.width) if self.portrait else (self.width, self.height)

    @property
    def depth_shape(self) -> tuple[int, int]:
        """(rows, cols) of depth frames after the orientation fix."""
        rows, cols = self.depth_height, self.depth_width
        return (cols, rows) if self.portrait else (rows, cols)

    @property
    def duration(self) -> float:
        """Seconds covered by the frames: N / fps, or the timestamp span scaled to N frame
        intervals when the app wrote timestamps (the two agree for an even frame rate)."""
        n = self.num_frames
        if self.timestamps is not None and n > 1:
            return float(self.timestamps[-1] - self.timestamps[0]) * n / (n - 1)
        return n / self.fps

    @property
    def landscape_intrinsics(self) -> np.ndarray:
        """K of the frames after the orientation fix (``image.to_landscape_intrinsics``)."""
        return image.to_landscape_intrinsics(self.intrinsics, self.height, self.portrait)

    def camera_to_world(self) -> np.ndarray:
        return pose.r3d_pose_to_matrix(self.poses)

    @classmethod
    def from_json(cls, raw: object, path: str | os.PathLike = "<metadata>") -> R3DMetadata:
        if not isinstance(raw, dict):
            raise R3DError(path, "metadata is not a JSON object")

        def positive_int(key: str) -> int:
            v = raw.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or v <= 0:
                raise R3DError(path, f"metadata '{key}' must be a positive integer, got {v!r}")
            return int(v)

        def float_array(key: str, shape_tail: tuple[int, ...], required: bool) -> np.ndarray | None:
            v = raw.get(key)
            if v is None:
                if required:
                    raise R3DError(path, f"metadata has no '{key}'")
                return None
            if isinstance(v, list) and not v and shape_tail:
                raise R3DError(path, f"recording has zero frames (empty '{key}')")
            try:
                a = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                raise R3DError(path, f"metadata '{key}' is not a numeric array of the expected shape") from None
            ok = a.shape[1:] == shape_tail and a.ndim == 1 + len(shape_tail)
            if not ok:
                want = f"(N, {shape_tail[0]})" if shape_tail else "a flat list"
                raise R3DError(path, f"metadata '{key}' has shape {a.shape}, expected {want}")
            if not np.all(np.isfinite(a)):
                raise R3DError(path, f"metadata '{key}' contains NaN or inf")
            return a

        w, h = positive_int("w"), positive_int("h")
        dw, dh = positive_int("dw"), positive_int("dh")
        fps = raw.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
            raise R3DError(path, f"metadata 'fps' must be a positive number, got {fps!r}")
        k = float_array("K", (), True)
        if k.shape != (9,):
            raise R3DError(path, f"metadata 'K' must hold 9 numbers, got {k.size}")
        intrinsics = k.reshape(3, 3).T  # stored column-major
        poses = float_array("poses", (7,), True)
        if np.any(np.linalg.norm(poses[:, :4], axis=1) < 1e-6):
            raise R3DError(path, "metadata 'poses' holds a zero quaternion")
        init = raw.get("initPose")
        init_pose = None
        if init is not None:
            init_pose = np.asarray(init, dtype=np.float64) if _is_numeric_list(init, 7) else None
        timestamps = float_array("frameTimestamps", (), False)
        if timestamps is not None and len(timestamps) != len(poses):
            timestamps = None  # the app sometimes writes a different count; fall back to fps
        gripper = float_array("gripper", (), False)
        if gripper is not None:
            if len(gripper) != len(poses):
                raise R3DError(path, f"metadata 'gripper' has {len(gripper)} values for {len(poses)} frames")
            if np.any(gripper < 0) or np.any(gripper > 1):
                raise R3DError(path, "metadata 'gripper' values must lie in [0, 1]")
        return cls(w, h, dw, dh, float(fps), intrinsics, poses, init_pose, timestamps, gripper, raw)


def _is_numeric_list(v: object, n: int) -> bool:
    return (
        isinstance(v, list)
        and len(v) == n
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    )


class R3DReader:
    """Lazy reader: metadata on open, then one ZIP member per call.

    All frame accessors return landscape-oriented arrays; they raise ``FrameError`` for a
    missing or corrupt member, so callers decide how to repair (the converter repeats or
    blanks the frame and counts it).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        try:
            self._zip = zipfile.ZipFile(self.path)
        except FileNotFoundError:
            raise R3DError(path, "file not found") from None
        except (zipfile.BadZipFile, OSError, ValueError) as e:
            raise R3DError(path, f"not a readable ZIP archive ({e})") from None
        try:
            self._names = set(self._zip.namelist())
            self.metadata = self._read_metadata()
            self._index_frames()
        except BaseException:
            self._zip.close()
            raise

    # -- setup
    def _read_metadata(self) -> R3DMetadata:
        if "metadata" not in self._names:
            raise R3DError(self.path, "no 'metadata' member")
        try:
            raw = json.loads(self._zip.read("metadata"))
        except Exception as e:  # zipfile raises many types on damaged archives
            raise R3DError(self.path, f"metadata is unreadable or not JSON ({e})") from None
        return R3DMetadata.from_json(raw, self.path)

    def _index_frames(self) -> None:
        present: dict[str, set[int]] = {"jpg": set(), "depth": set(), "conf": set()}
        for name in self._names:
            m = _MEMBER.match(name)
            if m:
                present[m.group(2)].add(int(m.group(1)))
        if not present["jpg"]:
            raise R3DError(self.path, "recording has zero frames (no rgbd/*.jpg)")
        n_meta = self.metadata.num_frames
        n_files = max(present["jpg"]) + 1
        if n_files != n_meta:
            raise R3DError(self.path, f"pose count != frame count: {n_meta} poses, {n_files} frames")
        self.has_confidence = bool(present["conf"])
        self.missing = {
            kind: sorted(set(range(n_meta)) - present[kind])
            for kind in (("jpg", "depth", "conf") if self.has_confidence else ("jpg", "depth"))
        }

    # -- context manager
    def close(self) -> None:
        self._zip.close()

    def __enter__(self) -> R3DReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __len__(self) -> int:
        return self.metadata.num_frames

    # -- members
    def _member(self, name: str) -> bytes:
        if name not in self._names:
            raise FrameError(f"missing member {name}")
        try:
            return self._zip.read(name)
        except Exception as e:  # BadZipFile, zlib.error, EOFError, CRC mismatch...
            raise FrameError(f"unreadable member {name} ({e})") from None

    def read_jpeg_bytes(self, i: int) -> bytes:
        return self._member(f"rgbd/{i}.jpg")

    def read_rgb(self, i: int, target: int | None = None) -> np.ndarray:
        """RGB uint8 frame, landscape. With ``target``, decoding is reduced by the largest power
        of two keeping both sides >= target (the caller then resizes to exactly target)."""
        md = self.metadata
        reduction = image.reduction_factor(md.width, md.height, target) if target else 1
        try:
            rgb = image.decode_jpeg(self.read_jpeg_bytes(i), md.width, md.height, reduction)
        except image.ImageDecodeError as e:
            raise FrameError(f"rgbd/{i}.jpg: {e}") from None
        return image.to_landscape_rgb(rgb, md.portrait)

    def read_depth_bytes(self, i: int) -> bytes:
        return self._member(f"rgbd/{i}.depth")

    def read_depth(self, i: int) -> np.ndarray:
        """Depth in metres, float32, landscape ``depth_shape``; NaN/inf/0 holes kept as they are."""
        return self.decode_plane(self.read_depth_bytes(i), np.float32, f"rgbd/{i}.depth")

    def read_confidence_bytes(self, i: int) -> bytes:
        return self._member(f"rgbd/{i}.conf")

    def read_confidence(self, i: int) -> np.ndarray:
        """Confidence uint8 (0 low, 1, 2 high), landscape ``depth_shape``."""
        return self.decode_plane(self.read_confidence_bytes(i), np.uint8, f"rgbd/{i}.conf")

    def decode_plane(self, data: bytes, dtype: type, name: str) -> np.ndarray:
        """Decode one depth (float32) or confidence (uint8) member's bytes, landscape."""
        md = self.metadata
        try:
            raw = lzfse.decompress(data)
        except Exception as e:  # lzfse raises its own error type or ValueError
            raise FrameError(f"{name}: not a valid LZFSE stream ({e})") from None
        expected = md.depth_height * md.depth_width * np.dtype(dtype).itemsize
        if len(raw) != expected:
            raise FrameError(f"{name}: {len(raw)} bytes, expected {expected} for {md.depth_width}x{md.depth_height}")
        plane = np.frombuffer(raw, dtype=dtype).reshape(md.depth_height, md.depth_width)
        return image.to_landscape_plane(plane, md.portrait)


class R3DWriter:
    """Writes a ``.r3d`` that this reader and the original Dobb-E scripts accept.

    Frames are given in the file's own orientation (portrait files take portrait frames:
    RGB ``h x w`` with ``h > w``, depth ``dh x dw``). Members are stored uncompressed (JPEG
    and LZFSE are compressed already). The archive is written to a temporary name and renamed
    on ``close()``, so a crash never leaves a truncated ``.r3d`` behind.
    """

    def __init__(self, path: str | os.PathLike, width: int, height: int, depth_width: int,
                 depth_height: int, intrinsics: np.ndarray, fps: float = 30.0,
                 jpeg_quality: int = 90, extra_metadata: dict | None = None):  # fmt: skip
        self.path = Path(path)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._zip = zipfile.ZipFile(self._tmp, "w", compression=zipfile.ZIP_STORED)
        self.width, self.height = width, height
        self.depth_width, self.depth_height = depth_width, depth_height
        self.intrinsics = np.asarray(intrinsics, dtype=np.float64)
        self.fps = fps
        self.jpeg_quality = jpeg_quality
        self.extra_metadata = dict(extra_metadata or {})
        self._poses: list[list[float]] = []
        self._timestamps: list[float] = []
        self._gripper: list[float] = []

    def add_frame(self, rgb: np.ndarray, depth: np.ndarray, pose_c2w: np.ndarray,
                  confidence: np.ndarray | None = None, timestamp: float | None = None,
                  gripper: float | None = None) -> None:  # fmt: skip
        """``pose_c2w``: 4x4 camera-to-world (ARKit convention) or a Record3D 7-vector."""
        i = len(self._poses)
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 ({self.height}, {self.width}, 3), got {rgb.dtype} {rgb.shape}")
        if depth.shape != (self.depth_height, self.depth_width):
            raise ValueError(f"depth must be ({self.depth_height}, {self.depth_width}), got {depth.shape}")
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])  # fmt: skip
        if not ok:
            raise ValueError("JPEG encoding failed")
        self._zip.writestr(f"rgbd/{i}.jpg", jpg.tobytes())
        self._zip.writestr(f"rgbd/{i}.depth", lzfse.compress(np.ascontiguousarray(depth, np.float32).tobytes()))
        if confidence is not None:
            if confidence.shape != depth.shape:
                raise ValueError(f"confidence must be {depth.shape}, got {confidence.shape}")
            self._zip.writestr(f"rgbd/{i}.conf", lzfse.compress(np.ascontiguousarray(confidence, np.uint8).tobytes()))
        p = np.asarray(pose_c2w, dtype=np.float64)
        p7 = pose.matrix_to_r3d_pose(p) if p.shape == (4, 4) else p.reshape(7)
        self._poses.append([float(x) for x in p7])
        self._timestamps.append(float(timestamp) if timestamp is not None else i / self.fps)
        if gripper is not None:
            self._gripper.append(float(gripper))

    def close(self) -> Path:
        """Write metadata and move the archive into place; returns the final path."""
        if self._gripper and len(self._gripper) != len(self._poses):
            raise ValueError("gripper must be given for every frame or for none")
        metadata = {
            "w": self.width, "h": self.height, "dw": self.depth_width, "dh": self.depth_height,
            "fps": self.fps,
            "K": [float(x) for x in self.intrinsics.T.reshape(-1)],  # column-major, as the app writes
            "poses": self._poses,
            "initPose": self._poses[0] if self._poses else [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            "frameTimestamps": self._timestamps,
            "cameraType": 1,
            **self.extra_metadata,
        }  # fmt: skip
        if self._gripper:
            metadata["gripper"] = self._gripper
        self._zip.writestr("metadata", json.dumps(metadata))
        self._zip.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._zip.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> R3DWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
