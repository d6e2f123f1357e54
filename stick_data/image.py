"""The one image path from a camera frame to the 256x256 frame stored in the dataset.

Used by the converter (JPEG frames from ``.r3d`` files) and, later, by the robot server
(frames streamed from the phone), so training data and robot input are made the same way:
orientation fixed to landscape, then squashed (no crop) to the model size. Downscaling goes
in exact halvings (box filter) while the image is at least twice the target, then one
bilinear resize; for JPEG input the halvings happen inside the decoder (DCT scaling), which
is what makes the converter fast.
"""

from __future__ import annotations

import cv2
import numpy as np

MODEL_FRAME_SIZE = 256  # HoNY videos are 256x256

_JPEG_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
                 8: cv2.IMREAD_REDUCED_COLOR_8}  # fmt: skip
# OpenCV >= 4.10 has libjpeg write RGB itself: the same pixels without a BGR->RGB pass over the frame.
_DECODE_RGB = getattr(cv2, "IMREAD_COLOR_RGB", None)
_JPEG_FLAGS = {r: (f & ~cv2.IMREAD_COLOR) | _DECODE_RGB if _DECODE_RGB else f for r, f in _JPEG_REDUCED.items()}


class ImageDecodeError(ValueError):
    """A JPEG that cannot be decoded, or decodes to an unexpected size."""


def reduction_factor(width: int, height: int, target: int = MODEL_FRAME_SIZE) -> int:
    """Largest power-of-two reduction (<= 8) that keeps both sides >= ``target``."""
    factor = 1
    while factor < 8 and width // (factor * 2) >= target and height // (factor * 2) >= target:
        factor *= 2
    return factor


def decode_jpeg(data: bytes, width: int, height: int, reduction: int = 1) -> np.ndarray:
    """Decode a JPEG of known size to RGB uint8, optionally reduced by 2/4/8 in the decoder.

    Raises ImageDecodeError for data that is not a complete JPEG (missing SOI/EOI markers:
    libjpeg would silently return a grey-filled partial image) or has the wrong size.
    """
    if len(data) < 4 or data[:2] != b"\xff\xd8":
        raise ImageDecodeError("not a JPEG (no SOI marker)")
    if data.rstrip(b"\x00")[-2:] != b"\xff\xd9":
        raise ImageDecodeError("truncated JPEG (no EOI marker)")
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), _JPEG_FLAGS[reduction])
    if decoded is None:
        raise ImageDecodeError("corrupt JPEG")
    expect = (-(-height // reduction), -(-width // reduction))
    if decoded.shape[:2] != expect:
        raise ImageDecodeError(f"JPEG is {decoded.shape[1]}x{decoded.shape[0]}, expected {expect[1]}x{expect[0]}")
    return decoded if _DECODE_RGB else cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)


def to_landscape_rgb(rgb: np.ndarray, portrait: bool) -> np.ndarray:
    """Portrait frames are rotated 90 degrees clockwise (the same rotation as their depth)."""
    return cv2.rotate(rgb, cv2.ROTATE_90_CLOCKWISE) if portrait else rgb


def to_landscape_plane(plane: np.ndarray, portrait: bool) -> np.ndarray:
    """A depth or confidence plane turned like its RGB frame (90 degrees clockwise when portrait)."""
    return np.ascontiguousarray(np.rot90(plane, -1)) if portrait else plane


def to_portrait_plane(plane: np.ndarray) -> np.ndarray:
    """A landscape image or plane as a portrait file or stream stores it: turned 90 degrees counter-clockwise
    (the inverse of ``to_landscape_plane``)."""
    return np.ascontiguousarray(np.rot90(plane, 1))


def to_portrait_intrinsics(k: np.ndarray, width: int) -> np.ndarray:
    """K after ``to_portrait_plane``: counter-clockwise maps pixel (u, v) to (v, W - 1 - u), W the landscape
    frame's width (the inverse of ``to_landscape_intrinsics``)."""
    k = np.asarray(k, dtype=np.float64)
    return np.array([[k[1, 1], 0.0, k[1, 2]], [0.0, k[0, 0], (width - 1) - k[0, 2]], [0.0, 0.0, 1.0]])


def to_landscape_intrinsics(k: np.ndarray, height: int, portrait: bool) -> np.ndarray:
    """K after the same turn: 90 degrees clockwise maps pixel (u, v) to (H - 1 - v, u), H the portrait
    frame's height."""
    k = np.asarray(k, dtype=np.float64)
    if not portrait:
        return k.copy()
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    return np.array([[fy, 0.0, height - 1 - cy], [0.0, fx, cx], [0.0, 0.0, 1.0]])


def resize_to_model(rgb: np.ndarray, size: int = MODEL_FRAME_SIZE) -> np.ndarray:
    """Squash an RGB frame to ``size`` x ``size``: box-filter halvings, then one bilinear step."""
    h, w = rgb.shape[:2]
    while h >= 2 * size and w >= 2 * size:
        rgb = cv2.resize(rgb, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        h, w = rgb.shape[:2]
    if (h, w) != (size, size):
        rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_LINEAR)
    return rgb


def camera_frame_to_model(rgb: np.ndarray, portrait: bool, size: int = MODEL_FRAME_SIZE) -> np.ndarray:
    """Full path for a raw RGB frame (e.g. streamed from the phone): orientation, then size."""
    return resize_to_model(to_landscape_rgb(rgb, portrait), size)
