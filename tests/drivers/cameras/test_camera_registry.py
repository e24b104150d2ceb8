"""``drivers/cameras/registry.py``: camera specs for a ``--camera`` option."""

from pathlib import Path

import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.cameras.registry import CameraSpec, open_camera, parse_camera_spec
from tests.support.camera_video import write_video


def test_specs_parse_into_their_parts():
    assert parse_camera_spec("usb:0") == CameraSpec("usb", 0)
    assert parse_camera_spec("usb:2?resize=1") == CameraSpec("usb", 2, resize=True)
    assert parse_camera_spec("video:/data/table.mp4?loop=1&fps=15") == \
        CameraSpec("video", Path("/data/table.mp4"), loop=True, fps=15.0)
    assert parse_camera_spec("video:rel/a.avi?resize=0") == CameraSpec("video", Path("rel/a.avi"))


@pytest.mark.parametrize("spec, message", [
    ("ros:/camera/image_raw", "unknown camera 'ros:/camera/image_raw'; expected one of: usb:N, video:PATH"),
    ("usb", "unknown camera"),
    ("usb:front", "usb:N needs a device index N"),
    ("usb:0?loop=1", "loop and fps are for video files"),
    ("video:", "video:PATH needs a file's path"),
    ("video:a.avi?speed=2", r"unknown option\(s\) \['speed'\]"),
    ("video:a.avi?fps=0", "fps must be a positive number"),
    ("video:a.avi?loop=yes", "loop is 1 or 0"),
])
def test_bad_specs_say_what_is_wrong(spec, message):
    with pytest.raises(ValueError, match=message):
        parse_camera_spec(spec)


def test_open_camera_opens_a_video_resized_only_when_asked(tmp_path):
    path = write_video(tmp_path / "small.avi", [np.full((240, 320, 3), 90, np.uint8)] * 3)
    with open_camera(f"video:{path}?loop=1") as camera:
        assert camera.read_latest(max_age_ms=500).image.shape == (240, 320, 3)
    with open_camera(f"video:{path}?loop=1&resize=1") as camera:  # to the workspace's camera
        assert camera.read_latest(max_age_ms=500).image.shape == (480, 640, 3)
    with open_camera(f"video:{path}?loop=1&resize=1", size=(160, 120)) as camera:
        assert camera.read_latest(max_age_ms=500).image.shape == (120, 160, 3)
    with pytest.raises(DriverError, match="no such file"):
        open_camera(f"video:{tmp_path / 'none.avi'}")
