"""``drivers/cameras/opencv_camera.py``: frames grabbed in the background, never stale data."""

import time

import cv2
import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.cameras.opencv_camera import OpenCvCamera
from tests.support.camera_video import sim_renders, write_video

CELLS = (Cell(2, 2), Cell(7, 4), Cell(12, 6))


@pytest.fixture(scope="module")
def renders():
    return sim_renders(CELLS)


@pytest.fixture(scope="module")
def video(renders, tmp_path_factory):
    # each render held for 4 frames at 20 fps: 0.2 s a cell, 0.6 s in all
    return write_video(tmp_path_factory.mktemp("video") / "sim.avi", [r for r in renders for _ in range(4)])


def _which(image, renders):
    return [i for i, r in enumerate(renders) if np.array_equal(image, r)]


def test_a_video_file_plays_as_a_camera_in_order_then_its_frames_go_stale(video, renders):
    seen, numbers = [], []
    with OpenCvCamera(video) as camera:
        assert camera.period_s == pytest.approx(0.05)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                latest = camera.read_latest(max_age_ms=200)
            except StaleFrameError as error:
                stale = str(error)
                break
            assert latest.image.dtype == np.uint8 and latest.image.shape == (480, 640, 3)
            which = _which(latest.image, renders)  # RGB, pixel for pixel (lossless video)
            assert len(which) == 1
            if not seen or seen[-1] != which[0]:
                seen.append(which[0])
            numbers.append(latest.sequence)
            time.sleep(0.01)
        else:
            pytest.fail("the video's frames never went stale")
    assert seen == [0, 1, 2]  # every cell, in order, none skipped at 20 fps
    assert numbers == sorted(numbers) and numbers[-1] == 11
    assert "the newest frame is" in stale and "at most 200 ms accepted: the video file ended after 12 frames" in stale


def test_a_looping_video_goes_on_and_a_size_resizes(video):
    with OpenCvCamera(video, loop=True, size=(320, 240), fps=100) as camera:
        time.sleep(0.4)  # 12 frames at up to 100 fps: round more than once
        latest = camera.read_latest(max_age_ms=100)
        assert latest.sequence > 12 and latest.image.shape == (240, 320, 3)


def test_bad_devices_and_files_are_clear_errors(tmp_path):
    with pytest.raises(DriverError, match=r"cannot open video file .*missing.avi: no such file"):
        OpenCvCamera(tmp_path / "missing.avi")
    (tmp_path / "notes.avi").write_text("not a video")
    with pytest.raises(DriverError, match="cannot open video file .*notes.avi"):
        OpenCvCamera(tmp_path / "notes.avi")
    with pytest.raises(DriverError, match=r"cannot open USB camera 93 \(/dev/video93\): no such device"):
        OpenCvCamera(93)
    with pytest.raises(ValueError, match="size must be"):
        OpenCvCamera(tmp_path / "missing.avi", size=(0, 480))


def test_a_grey_video_comes_as_rgb(tmp_path):
    path = tmp_path / "grey.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 20, (64, 48), isColor=False)
    for value in (30, 200):
        writer.write(np.full((48, 64), value, np.uint8))
    writer.release()
    with OpenCvCamera(path) as camera:
        image = camera.read_latest(max_age_ms=500).image
    assert image.shape == (48, 64, 3) and len(np.unique(image)) == 1
