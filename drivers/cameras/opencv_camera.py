"""A camera read through OpenCV: a USB (V4L2) device by its index, or a video file by its path.

A thread grabs frames as they come (a device's own rate; a video file's frames paced at its frame
rate, as a camera would give them) and keeps only the newest; ``read_latest(max_age_ms)`` hands it
out, or raises ``StaleFrameError`` once it is older than asked (a device that stopped, a video file
that ended without ``loop``). OpenCV's BGR is turned into RGB; a grey frame into three equal
channels. ``size=(width, height)`` resizes every frame to it (``cv2.INTER_AREA``); without it the
frames are as the source gives them, and whoever needs another size says so (``camera_override``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.drivers.cameras.camera import Camera, CameraImage

__all__ = ["OpenCvCamera"]

_FIRST_FRAME_S = 5.0  # a source that gives no first frame within this is refused
_DEFAULT_FPS = 30.0  # a video file that states no frame rate is paced at this


class OpenCvCamera(Camera):
    """Frames from ``source``: an ``int`` (or a digit string) is a USB device index, anything else
    a video file's path. ``loop``: a video file starts again at its end. ``fps``: pace a video
    file at this rate instead of its own. Opened and grabbing once built; ``DriverError`` for a
    device or file that cannot be opened or gives no frame."""

    def __init__(self, source: int | str | Path, *, size: tuple[int, int] | None = None, loop: bool = False,
                 fps: float | None = None) -> None:
        self.is_device = isinstance(source, int) or (isinstance(source, str) and source.isdigit())
        self.source = int(source) if self.is_device else Path(source)
        if size is not None and (len(size) != 2 or min(size) <= 0):
            raise ValueError(f"size must be (width, height) in pixels, got {size!r}")
        if fps is not None and not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.size = None if size is None else (int(size[0]), int(size[1]))
        self.loop = bool(loop)
        self._capture = self._open()
        rate = fps or (None if self.is_device else self._capture.get(cv2.CAP_PROP_FPS))
        self.period_s = None if self.is_device else 1.0 / (rate if rate and rate > 0 else _DEFAULT_FPS)
        self._lock = threading.Lock()
        self._latest: CameraImage | None = None
        self._error: str | None = None  # why grabbing ended (None: it goes on)
        self._stop = threading.Event()
        self._first = threading.Event()
        self._thread = threading.Thread(target=self._grab, name=f"camera-{self.name}", daemon=True)
        self._thread.start()
        if not self._first.wait(_FIRST_FRAME_S):
            self.close()
            raise DriverError(f"{self.name}: no frame within {_FIRST_FRAME_S:g} s")
        if self._latest is None:
            reason = self._error
            self.close()
            raise DriverError(f"{self.name}: no frame could be read ({reason})")

    @property
    def name(self) -> str:
        return f"USB camera {self.source} (/dev/video{self.source})" if self.is_device else f"video file {self.source}"

    def _open(self) -> cv2.VideoCapture:
        if self.is_device:
            capture = cv2.VideoCapture(self.source)
            if not capture.isOpened():
                capture.release()
                raise DriverError(f"cannot open {self.name}: no such device, or it is busy "
                                  "(list the devices with `v4l2-ctl --list-devices`)")
            return capture
        if not self.source.is_file():
            raise DriverError(f"cannot open {self.name}: " + ("it is a folder" if self.source.exists() else "no such file"))
        capture = cv2.VideoCapture(str(self.source))
        if not capture.isOpened():
            capture.release()
            raise DriverError(f"cannot open {self.name}: not a video OpenCV (FFmpeg) can read")
        return capture

    # -- the grab thread -------------------------------------------------------------------------
    def _grab(self) -> None:
        sequence, due = 0, time.monotonic()
        try:
            while not self._stop.is_set():
                ok, raw = self._capture.read()
                if not ok and not self.is_device and self.loop and sequence > 0:
                    self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    ok, raw = self._capture.read()
                if not ok:
                    self._error = (f"the video file ended after {sequence} frames" if not self.is_device
                                   else "the device gave no frame (unplugged?)")
                    return
                image = self._convert(raw)
                if self.period_s is not None:  # a video file: each frame when a camera would give it
                    if self._stop.wait(max(due - time.monotonic(), 0.0)):
                        return
                    due = max(due + self.period_s, time.monotonic() - self.period_s)
                with self._lock:
                    self._latest = CameraImage(image, time.monotonic(), sequence)
                sequence += 1
                self._first.set()
        except Exception as error:  # the reader learns of it from read_latest
            self._error = f"grabbing failed: {type(error).__name__}: {error}"
        finally:
            self._first.set()

    def _convert(self, raw: np.ndarray) -> np.ndarray:
        if raw.ndim == 2:
            image = cv2.cvtColor(raw, cv2.COLOR_GRAY2RGB)
        elif raw.shape[2] == 4:
            image = cv2.cvtColor(raw, cv2.COLOR_BGRA2RGB)
        else:
            image = cv2.cvtColor(raw, cv2.COLOR_BGR2RGB)
        if self.size is not None and (image.shape[1], image.shape[0]) != self.size:
            image = cv2.resize(image, self.size, interpolation=cv2.INTER_AREA)
        return np.ascontiguousarray(image, dtype=np.uint8)

    # -- Camera ----------------------------------------------------------------------------------
    def read_latest(self, max_age_ms: float) -> CameraImage:
        if not max_age_ms > 0:
            raise ValueError(f"max_age_ms must be positive, got {max_age_ms!r}")
        with self._lock:
            latest = self._latest
        if latest is None:
            raise StaleFrameError(f"{self.name}: no frame yet")
        age_ms = (time.monotonic() - latest.grabbed) * 1000.0
        if age_ms > max_age_ms:
            why = f": {self._error}" if self._error else ""
            raise StaleFrameError(f"{self.name}: the newest frame is {age_ms:.0f} ms old, at most {max_age_ms:g} ms "
                                  f"accepted{why}")
        return latest

    def close(self) -> None:
        self._stop.set()
        thread = getattr(self, "_thread", None)
        if thread is not None and thread.is_alive() and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        capture = getattr(self, "_capture", None)
        if capture is not None:
            capture.release()

    def describe(self) -> dict:
        return {"camera": "opencv", "source": str(self.source), "device": self.is_device,
                "size": None if self.size is None else list(self.size), "loop": self.loop}
