"""A video file played the way a live camera's driver delivers frames: what lag is measured against.

``LiveVideoCapture(path, queue=4)`` offers the methods of ``cv2.VideoCapture`` a camera reader
uses (``grab``, ``retrieve``, ``read``, ``get``, ``set``, ``isOpened``, ``release``,
``getBackendName``). A thread decodes the file through OpenCV at its real frame rate (looping)
whether or not anyone reads, as a sensor exposes frames on its own clock, and puts each into a
queue of ``queue`` buffers; when every buffer is full the new frame is dropped, as a V4L2 driver
with no free buffer does. So a reader that asks less often than the camera delivers gets frames
that waited in the queue: up to ``queue`` periods old. ``capture_times`` holds, for every frame
``retrieve`` handed out (in order), when it was made (``time.monotonic()``): the truth a test or
a bench measures a reader's frames against. ``retrieve_s``: how long a ``retrieve`` takes (decoding
a large MJPEG frame can take longer than a period: the queue then fills while the reader decodes).
``stop_delivering()`` stalls it like an unplugged
camera: ``grab`` then blocks ``grab_timeout_s`` and fails.
"""

from __future__ import annotations

import collections
import threading
import time
from pathlib import Path

import cv2
import numpy as np

__all__ = ["LiveVideoCapture"]

_DEFAULT_FPS = 30.0  # a file that states no frame rate


class LiveVideoCapture:
    def __init__(self, path: str | Path, *, queue: int = 4, fps: float | None = None,
                 grab_timeout_s: float = 1.0, retrieve_s: float = 0.0) -> None:
        if queue < 1:
            raise ValueError(f"queue must be at least 1 buffer, got {queue!r}")
        self.path = Path(path)
        self._file = cv2.VideoCapture(str(self.path))
        if not self._file.isOpened():
            raise ValueError(f"cannot read {self.path} as a video")
        rate = fps or self._file.get(cv2.CAP_PROP_FPS)
        self.fps = float(rate) if rate and rate > 0 else _DEFAULT_FPS
        self.grab_timeout_s = float(grab_timeout_s)
        self.retrieve_s = float(retrieve_s)
        self.capture_times: list[float] = []
        self.dropped = 0  # frames made while every buffer was full
        self._queue: collections.deque[tuple[np.ndarray, float]] = collections.deque()
        self._size = int(queue)
        self._current: tuple[np.ndarray, float] | None = None
        self._ready = threading.Condition()
        self._delivering = threading.Event()
        self._delivering.set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._make_frames, name=f"live-video-{self.path.name}", daemon=True)
        self._thread.start()

    def _make_frames(self) -> None:
        period, due = 1.0 / self.fps, time.monotonic()
        while not self._stop.is_set():
            ok, frame = self._file.read()
            if not ok:  # the end: round again, a camera does not end
                self._file.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, frame = self._file.read()
                if not ok:
                    return
            if self._stop.wait(max(due - time.monotonic(), 0.0)):
                return
            due = max(due + period, time.monotonic() - period)
            if not self._delivering.is_set():
                continue
            with self._ready:
                if len(self._queue) >= self._size:
                    self.dropped += 1
                else:
                    self._queue.append((frame, time.monotonic()))
                    self._ready.notify_all()

    def stop_delivering(self) -> None:
        """From now on no frame comes (a camera unplugged, a driver hung)."""
        self._delivering.clear()

    # -- what cv2.VideoCapture offers a reader ------------------------------------------------------
    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return not self._stop.is_set()

    def getBackendName(self) -> str:  # noqa: N802
        return "live-video"

    def grab(self) -> bool:
        with self._ready:
            if not self._ready.wait_for(lambda: self._queue or self._stop.is_set(), self.grab_timeout_s):
                return False
            if not self._queue:
                return False
            self._current = self._queue.popleft()
            return True

    def retrieve(self) -> tuple[bool, np.ndarray | None]:
        if self._current is None:
            return False, None
        frame, made = self._current
        self._current = None
        if self.retrieve_s:
            time.sleep(self.retrieve_s)
        self.capture_times.append(made)
        return True, frame.copy()

    def read(self) -> tuple[bool, np.ndarray | None]:
        return self.retrieve() if self.grab() else (False, None)

    def get(self, prop: int) -> float:
        if prop == cv2.CAP_PROP_FPS:
            return self.fps
        if prop == cv2.CAP_PROP_BUFFERSIZE:
            return float(self._size)
        return 0.0

    def set(self, prop: int, value: float) -> bool:
        return False  # as many backends: the buffers are the driver's

    def release(self) -> None:
        self._stop.set()
        with self._ready:
            self._ready.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._file.release()
