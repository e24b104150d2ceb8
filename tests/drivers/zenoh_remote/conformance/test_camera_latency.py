"""Pixels changed between frames: what the camera latency check counts."""

import numpy as np
import pytest

from lfp_baxter.drivers.zenoh_remote.conformance.camera_latency import changed_pixels
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed


def test_changed_pixels_counts_pixels_over_the_threshold_in_any_channel():
    a = np.full((4, 5, 3), 100, np.uint8)
    b = a.copy()
    b[0, 0, 2] = 126  # over 25
    b[1, 1, 0] = 125  # not over
    b[2, 2] = 0  # all channels: one pixel
    b[3, 3, 1] = 74  # darker by 26: over
    assert changed_pixels(a, b, 25) == 3
    assert changed_pixels(b, a, 25) == 3 and changed_pixels(a, a, 0) == 0


def test_frames_of_two_sizes_fail():
    with pytest.raises(Failed, match="frames of two sizes"):
        changed_pixels(np.zeros((4, 5, 3), np.uint8), np.zeros((5, 4, 3), np.uint8), 25)
