"""``compass.runtime.messages``: ROS 2 messages to the Navigator's inputs, without ROS."""

from __future__ import annotations

import numpy as np
import pytest

from compass.runtime.messages import Odometry, OdometryBuffer, image_to_rgb


def test_images_pair_with_the_latest_odometry_not_newer_than_them():
    buf = OdometryBuffer()
    for t in (0.1, 0.15, 0.2, 0.25):
        buf.add(Odometry(t, np.full(3, t), np.zeros(3), "odom"))
    assert buf.at(0.2).stamp == 0.2 and buf.at(0.24).stamp == 0.2 and buf.at(0.05) is None
    buf.add(Odometry(0.12, np.zeros(3), np.zeros(3), "odom"))  # late arrival, kept in order
    assert buf.at(0.13).stamp == 0.12


def test_image_conversion_handles_encodings_and_row_padding():
    class Img:
        def __init__(self, data, h, w, enc, step):
            self.data, self.height, self.width, self.encoding, self.step = data, h, w, enc, step

    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.concatenate([rgb.reshape(2, 9), np.zeros((2, 3), np.uint8)], 1)  # step 12
    assert np.array_equal(image_to_rgb(Img(padded.tobytes(), 2, 3, "rgb8", 12), (2, 3)), rgb)
    bgr = rgb[..., ::-1].copy()
    assert np.array_equal(image_to_rgb(Img(bgr.tobytes(), 2, 3, "bgr8", 9), (2, 3)), rgb)
    with pytest.raises(ValueError, match="encoding"):
        image_to_rgb(Img(b"\0" * 12, 2, 3, "16UC1", 6), (2, 3))
    with pytest.raises(ValueError, match="bytes"):
        image_to_rgb(Img(b"\0" * 5, 2, 3, "rgb8", 9), (2, 3))
