"""stick_data.image: JPEG frames decode to RGB (red stays red) at every DCT reduction, with the pixels of
OpenCV's own BGR decode, channels swapped."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stick_data import image


@pytest.mark.parametrize("reduction", [1, 2, 4, 8])
def test_decode_jpeg_is_rgb_with_the_decoders_pixels(reduction):
    rng = np.random.default_rng(reduction)
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[..., 0] = 220  # red
    rgb[:, 160:] = rng.integers(0, 256, (240, 160, 3), dtype=np.uint8)
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    got = image.decode_jpeg(jpeg.tobytes(), 320, 240, reduction)
    assert got.shape == (240 // reduction, 320 // reduction, 3)
    flags = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
             8: cv2.IMREAD_REDUCED_COLOR_8}[reduction]  # fmt: skip
    np.testing.assert_array_equal(got, cv2.imdecode(jpeg, flags)[..., ::-1])
    left = got[:, : got.shape[1] // 4].reshape(-1, 3).mean(axis=0)
    assert left[0] > 200 and left[1] < 30 and left[2] < 30


def test_decode_jpeg_names_a_truncated_file():
    ok, jpeg = cv2.imencode(".jpg", np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(image.ImageDecodeError, match="truncated JPEG"):
        image.decode_jpeg(jpeg.tobytes()[:-10], 16, 16)
