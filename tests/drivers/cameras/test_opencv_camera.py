"""``drivers/cameras/opencv_camera.py``: frames grabbed in the background, never stale data."""

import time

import cv2
import numpy as np
import pytest

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.cameras.live_video import LiveVideoCapture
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


# Margins for a loaded machine: a thread may wait this long for a core.
MARGIN_S = 0.1


def test_a_slow_reader_of_a_live_camera_gets_the_newest_frame_not_a_queued_one(video):
    # 20 fps, a driver queue of 10 frames (0.5 s) full before the camera opens, and a decode slower
    # than a period (the queue fills while each frame is decoded): a plain read() loop would hand
    # out frames half a second old.
    capture = LiveVideoCapture(video, queue=10, retrieve_s=0.07)
    time.sleep(0.6)
    period = 1 / capture.fps
    with OpenCvCamera(capture) as camera:
        assert camera.live and camera.period_s == pytest.approx(period)
        sequences = []
        for _ in range(8):
            time.sleep(0.2)  # a slow reader: one frame in four
            latest = camera.read_latest(max_age_ms=1000)
            now = time.monotonic()
            made = capture.capture_times[latest.sequence]  # when the double made the frame handed out
            # a decode slower than a period: the newest is up to a period and two decodes old (opencv_camera)
            assert now - made <= period + 2 * capture.retrieve_s + MARGIN_S, "a queued frame was handed out"
            assert 0 <= latest.captured - made <= period + MARGIN_S  # its stamp is its capture, not its read
            assert latest.age_s(now) == pytest.approx(now - latest.captured)
            sequences.append(latest.sequence)
        buffering = camera.describe()["buffering"]
    assert sequences == sorted(sequences) and len(set(sequences)) == len(sequences)
    assert buffering["dropped_queued"] >= 9 and buffering["deepest_queue"] >= 9  # the full queue, drained


def test_a_live_camera_that_stops_delivering_goes_stale_after_its_bound(video):
    capture = LiveVideoCapture(video, grab_timeout_s=0.5)
    with OpenCvCamera(capture) as camera:
        bound_ms = (camera.period_s + MARGIN_S) * 1000
        camera.read_latest(max_age_ms=bound_ms)
        capture.stop_delivering()
        stopped = time.monotonic()
        while True:
            try:
                last = camera.read_latest(max_age_ms=bound_ms)
            except StaleFrameError as error:
                refused = time.monotonic()
                stale = str(error)
                break
            assert time.monotonic() - stopped < 2, "a camera that stopped still gave fresh frames"
            time.sleep(0.005)
        # refused once its newest frame passed the bound, not later
        assert refused - last.captured <= bound_ms / 1000 + MARGIN_S
        assert f"at most {bound_ms:g} ms accepted" in stale
        time.sleep(0.7)  # the stalled grab gives up (grab_timeout_s): the reason is given
        with pytest.raises(StaleFrameError, match="the camera gave no frame"):
            camera.read_latest(max_age_ms=bound_ms)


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
    with pytest.raises(TypeError, match="an opened capture"):
        OpenCvCamera(object())


def test_a_grey_video_comes_as_rgb(tmp_path):
    path = tmp_path / "grey.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 20, (64, 48), isColor=False)
    for value in (30, 200):
        writer.write(np.full((48, 64), value, np.uint8))
    writer.release()
    with OpenCvCamera(path) as camera:
        image = camera.read_latest(max_age_ms=500).image
    assert image.shape == (48, 64, 3) and len(np.unique(image)) == 1
