"""A camera read through OpenCV: a USB (V4L2) device by its index, a video file by its path, or any
opened capture (``cv2.VideoCapture`` or an object with its methods) played as a live camera.

A thread grabs frames as they come and keeps only the newest; ``read_latest(max_age_ms)`` hands it
out, or raises ``StaleFrameError`` once it is older than asked (a device that stopped, a video file
that ended without ``loop``). Every frame is stamped with the time it was captured
(``CameraImage.captured``, ``time.monotonic()``'s clock), so its age is known.

* **A live camera never lags.** Its driver keeps a queue of frames (V4L2: a few buffers, filled
  while nobody reads): a reader that asks less often than the camera delivers would get frames
  that waited there. The grab thread empties the queue instead: a ``grab()`` that found a frame
  waiting (it returned at once, under a quarter of a period; or, on V4L2, the buffer's own
  timestamp is older than three quarters of one) is dropped and the next grabbed, until one had to
  be waited for: that one, just captured, is retrieved and kept. So the frame handed out is at most
  about one camera period plus its decode old, whatever the reader's rate (a decode slower than a
  period: a period plus two decodes, the frame that came during one decode being dropped for the
  next).
  ``CAP_PROP_BUFFERSIZE`` is not relied on: only some backends honour it (V4L2; with one buffer
  some drivers halve the frame rate, having nowhere to put the next frame while one is read) and
  the others ignore it, while draining works on every backend. ``buffering`` counts what was found
  queued (``describe()`` reports it).
* **A video file is paced** at its frame rate (or ``fps``), each frame stamped when a camera would
  have given it; it has no queue.

OpenCV's BGR is turned into RGB; a grey frame into three equal channels. ``size=(width, height)``
resizes every frame to it (``cv2.INTER_AREA``); without it the frames are as the source gives
them, and whoever needs another size says so (``camera_override``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.core.errors import DriverError, StaleFrameError
from lfp_baxter.drivers.cameras.camera import Camera, CameraImage

__all__ = ["Buffering", "OpenCvCamera"]

_FIRST_FRAME_S = 5.0  # a source that gives no first frame within this is refused
_DEFAULT_FPS = 30.0  # a source that states no frame rate is taken (a file: paced) at this
_WAITED_GRAB = 0.25  # a grab returning in under this many periods found a frame already queued
_WAITED_STAMP = 0.75  # a V4L2 buffer stamped more than this many periods ago had waited in the queue
_MAX_DRAIN = 16  # frames dropped in a row at most (a camera that always has one ready still gives frames)
_SANE_STAMP_S = 1.0  # a buffer timestamp further back than this is not on the monotonic clock: unused


@dataclass
class Buffering:
    """What a live camera's grab thread found in its driver's queue: ``frames`` kept, ``dropped``
    (had waited in the queue), ``deepest`` (most found waiting before one fresh frame)."""

    frames: int = 0
    dropped: int = 0
    deepest: int = 0

    def as_dict(self) -> dict:
        return {"frames": self.frames, "dropped_queued": self.dropped, "deepest_queue": self.deepest}


class OpenCvCamera(Camera):
    """Frames from ``source``: an ``int`` (or a digit string) is a USB device index, a path a video
    file, an opened capture (``grab``/``retrieve``/``get``/``release``, e.g. ``cv2.VideoCapture``
    or ``lfp_baxter.drivers.cameras.live_video.LiveVideoCapture``) a live camera, released on
    ``close``. ``loop``: a video file starts again at its end. ``fps``: pace a video file at this
    rate instead of its own. Opened and grabbing once built; ``DriverError`` for a device or file
    that cannot be opened or gives no frame."""

    def __init__(self, source, *, size: tuple[int, int] | None = None, loop: bool = False,
                 fps: float | None = None) -> None:
        given = None if isinstance(source, (int, str, Path)) else source
        self.is_device = given is None and (isinstance(source, int) or (isinstance(source, str) and source.isdigit()))
        self.live = self.is_device or given is not None  # frames as a driver delivers them, not paced here
        if given is not None and not all(hasattr(given, m) for m in ("grab", "retrieve", "get", "release")):
            raise TypeError(f"source must be a device index, a video file's path or an opened capture, "
                            f"got {type(source).__name__}")
        self.source = given if given is not None else int(source) if self.is_device else Path(source)
        if size is not None and (len(size) != 2 or min(size) <= 0):
            raise ValueError(f"size must be (width, height) in pixels, got {size!r}")
        if fps is not None and not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        if fps is not None and self.live:
            raise ValueError("fps paces a video file; a live camera delivers at its own rate")
        self.size = None if size is None else (int(size[0]), int(size[1]))
        self.loop = bool(loop)
        self._capture = given if given is not None else self._open()
        rate = fps or self._capture.get(cv2.CAP_PROP_FPS)
        self.period_s = 1.0 / (rate if rate and rate > 0 else _DEFAULT_FPS)
        self.buffering = Buffering()
        self._lock = threading.Lock()
        self._latest: CameraImage | None = None
        self._error: str | None = None  # why grabbing ended (None: it goes on)
        self._stop = threading.Event()
        self._first = threading.Event()
        self._thread = threading.Thread(target=self._grab_live if self.live else self._grab_paced,
                                        name=f"camera-{self.name}", daemon=True)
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
        if self.is_device:
            return f"USB camera {self.source} (/dev/video{self.source})"
        if self.live:
            return f"live camera ({_backend(self.source)})"
        return f"video file {self.source}"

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

    # -- the grab threads ------------------------------------------------------------------------
    def _grab_live(self) -> None:
        sequence, stamped = 0, _backend(self._capture) == "V4L2"
        try:
            while not self._stop.is_set():
                dropped = -1
                while True:  # grab until a frame had to be waited for: the queue is then empty
                    asked = time.monotonic()
                    if not self._capture.grab():
                        self._error = "the camera gave no frame (unplugged? its driver stopped?)"
                        return
                    got = time.monotonic()
                    captured = self._buffer_stamp(got) if stamped else None
                    dropped += 1
                    if not self._waited(asked, got, captured) or dropped >= _MAX_DRAIN or self._stop.is_set():
                        break
                ok, raw = self._capture.retrieve()
                if not ok:
                    self._error = "the camera's frame could not be decoded"
                    return
                self._keep(self._convert(raw), captured if captured is not None else got, sequence)
                sequence += 1
                self.buffering.frames += 1
                self.buffering.dropped += dropped
                self.buffering.deepest = max(self.buffering.deepest, dropped)
        except Exception as error:  # the reader learns of it from read_latest
            self._error = f"grabbing failed: {type(error).__name__}: {error}"
        finally:
            self._first.set()

    def _waited(self, asked: float, got: float, captured: float | None) -> bool:
        """Whether the frame just grabbed had waited in the driver's queue (see the module docstring)."""
        if captured is not None:
            return got - captured > _WAITED_STAMP * self.period_s
        return got - asked < _WAITED_GRAB * self.period_s

    def _buffer_stamp(self, now: float) -> float | None:
        """V4L2's timestamp of the buffer just grabbed, on the monotonic clock (its default); None
        where it is not plausibly that clock's."""
        stamp = self._capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        return stamp if 0.0 <= now - stamp <= _SANE_STAMP_S else None

    def _grab_paced(self) -> None:
        sequence, due = 0, time.monotonic()
        try:
            while not self._stop.is_set():
                ok, raw = self._capture.read()
                if not ok and self.loop and sequence > 0:
                    self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                    ok, raw = self._capture.read()
                if not ok:
                    self._error = f"the video file ended after {sequence} frames"
                    return
                image = self._convert(raw)
                # each frame when a camera would give it
                if self._stop.wait(max(due - time.monotonic(), 0.0)):
                    return
                due = max(due + self.period_s, time.monotonic() - self.period_s)
                self._keep(image, time.monotonic(), sequence)
                sequence += 1
        except Exception as error:  # the reader learns of it from read_latest
            self._error = f"grabbing failed: {type(error).__name__}: {error}"
        finally:
            self._first.set()

    def _keep(self, image: np.ndarray, captured: float, sequence: int) -> None:
        with self._lock:
            self._latest = CameraImage(image, captured, sequence)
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
        age_ms = latest.age_s() * 1000.0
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
        described = {"camera": "opencv", "source": self.name if self.live and not self.is_device else str(self.source),
                     "device": self.is_device, "size": None if self.size is None else list(self.size),
                     "loop": self.loop, "period_s": self.period_s}
        return {**described, "buffering": self.buffering.as_dict()} if self.live else described


def _backend(capture) -> str:
    try:
        return str(capture.getBackendName())
    except Exception:  # OpenCV raises for a capture not opened, and an object may not have it
        return type(capture).__name__
