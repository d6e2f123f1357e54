"""H.264 video through PyAV (bundled FFmpeg): OpenCV cannot write H.264 here and decord crashes.

Encoding is streaming and deterministic (single-threaded x264, fixed options), so converting
the same recording twice gives the same frames. A short GOP keeps random access cheap for
the training loaders.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np


@dataclass(frozen=True)
class VideoSettings:
    crf: int = 30  # as the original Dobb-E
    preset: str = "veryfast"  # ~1.1 ms/frame at 256x256 on one core; "superfast" ~0.6 ms, larger files
    gop: int = 30  # keyframe every second: random access of 32 frames ~5x faster than GOP 250


def _rate(fps: float) -> Fraction:
    return Fraction(fps).limit_denominator(1001)


class H264Writer:
    """Streams RGB uint8 frames of one size into an ``.mp4`` (yuv420p)."""

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float,
                 settings: VideoSettings = VideoSettings()):  # fmt: skip
        self.path = Path(path)
        self._container = av.open(str(self.path), mode="w", format="mp4")
        self._stream = self._container.add_stream("libx264", rate=_rate(fps))
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"crf": str(settings.crf), "preset": settings.preset, "g": str(settings.gop)}
        self._stream.codec_context.thread_count = 1  # deterministic; parallelism is across recordings
        self.frames_written = 0

    def write(self, rgb: np.ndarray) -> None:
        frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames_written += 1

    def close(self) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()

    def __enter__(self) -> H264Writer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class VideoInfo:
    frames: int
    width: int
    height: int
    fps: float
    codec: str


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Header facts; ``frames`` is counted by demuxing (cheap, no decoding)."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        n = sum(1 for p in c.demux(s) if p.size > 0)
        return VideoInfo(
            n, s.codec_context.width, s.codec_context.height, float(s.average_rate or 0), s.codec_context.name
        )


def iter_video(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """Decode frames one by one (sequential decoding is fast; memory stays at one frame)."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        s.thread_type = "AUTO"
        for f in c.decode(s):
            # threads=1: swscale's automatic thread pool makes forked children hang when they decode
            yield f.to_ndarray(format="rgb24", threads=1)


def read_video(path: str | os.PathLike) -> np.ndarray:
    """Decode every frame sequentially: ``(N, H, W, 3)`` RGB uint8."""
    frames = list(iter_video(path))
    if not frames:
        raise ValueError(f"{path}: video has no frames")
    return np.stack(frames)
