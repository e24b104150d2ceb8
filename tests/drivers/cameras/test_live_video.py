"""``drivers/cameras/live_video.py``: a video file delivered as a live camera's driver would."""

import time

import numpy as np
import pytest

from lfp_baxter.drivers.cameras.live_video import LiveVideoCapture
from tests.support.camera_video import write_video


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    frames = [np.full((48, 64, 3), v, np.uint8) for v in (10, 90, 170)]
    return write_video(tmp_path_factory.mktemp("live") / "grey.avi", frames, fps=40.0)


def test_frames_come_at_the_files_rate_and_wait_in_a_queue_that_drops_the_new_when_full(video):
    capture = LiveVideoCapture(video, queue=3)
    try:
        assert capture.fps == pytest.approx(40.0) and capture.isOpened()
        time.sleep(0.5)  # 20 frames made, nobody reading: 3 kept, the rest dropped
        assert capture.dropped >= 10
        ages = []
        for _ in range(3):
            ok, frame = capture.read()
            assert ok and frame.shape == (48, 64, 3)
            ages.append(time.monotonic() - capture.capture_times[-1])
        assert min(ages) > 0.3  # the queued frames are the old ones
        ok, _ = capture.read()  # the queue is empty: the next is waited for, fresh
        assert ok and time.monotonic() - capture.capture_times[-1] < 0.1
    finally:
        capture.release()
    assert not capture.isOpened()


def test_a_capture_that_stops_delivering_fails_its_grab_after_the_timeout(video):
    capture = LiveVideoCapture(video, grab_timeout_s=0.3)
    try:
        assert capture.grab()
        capture.stop_delivering()
        while capture.grab():  # what was queued before it stopped
            pass
        started = time.monotonic()
        assert not capture.grab()
        assert 0.25 <= time.monotonic() - started < 1.0
    finally:
        capture.release()


def test_a_file_that_is_not_a_video_is_refused(tmp_path):
    (tmp_path / "notes.avi").write_text("no video")
    with pytest.raises(ValueError, match="cannot read .*notes.avi as a video"):
        LiveVideoCapture(tmp_path / "notes.avi")
    with pytest.raises(ValueError, match="queue must be"):
        LiveVideoCapture(tmp_path / "notes.avi", queue=0)
