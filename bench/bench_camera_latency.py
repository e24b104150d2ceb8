"""How old a slow reader's camera frames are: a plain ``read()`` loop against ``OpenCvCamera``.

    python bench/bench_camera_latency.py [--reads 25] [--every 0.2]

A live camera is played by ``LiveVideoCapture`` (drivers/cameras/live_video.py): a video file's
frames made at its real rate (30 fps) into a driver queue of 4 buffers that drops new frames when
full, as V4L2 does. A reader asks for a frame every ``--every`` seconds, and each frame's true
age (now minus when the double made it) is measured, for a decode that keeps up and for one
slower than a period. The plain loop is what a camera thread does without draining (read(), keep
the newest, stamp it when read). Then the camera stops delivering and the time until
``read_latest`` refuses its frames is measured. Writes the "Camera frame age" section of
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.errors import StaleFrameError  # noqa: E402
from lfp_baxter.drivers.cameras.live_video import LiveVideoCapture  # noqa: E402
from lfp_baxter.drivers.cameras.opencv_camera import OpenCvCamera  # noqa: E402

FPS = 30.0
QUEUE = 4  # buffers: what V4L2 drivers commonly keep
DECODES_S = (0.0, 0.05)  # a decode that keeps up; one slower than a 33 ms period (a large MJPEG frame)
MARGIN_S = 0.1  # the bound the camera is held to: one period plus this


def _video(folder: Path) -> Path:
    path = folder / "live.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), FPS, (640, 480))
    rng = np.random.default_rng(0)
    for _ in range(30):
        writer.write(rng.integers(0, 255, (480, 640, 3), np.uint8))
    writer.release()
    return path


class _PlainLoop:
    """read() in a thread, the newest kept: a camera thread that does not drain its driver's queue."""

    def __init__(self, capture: LiveVideoCapture) -> None:
        self.capture, self.latest, self.stop = capture, None, threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        count = 0
        while not self.stop.is_set():
            ok, _ = self.capture.read()
            if ok:
                self.latest = count
                count += 1

    def newest(self) -> int:
        return self.latest

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=3)
        self.capture.release()


def _ages_ms(video: Path, decode_s: float, reads: int, every: float, drained: bool) -> list[float]:
    capture = LiveVideoCapture(video, queue=QUEUE, retrieve_s=decode_s)
    reader = OpenCvCamera(capture) if drained else _PlainLoop(capture)
    ages, phase = [], np.random.default_rng(1)
    try:
        time.sleep(0.5)
        for _ in range(reads):
            time.sleep(every + phase.uniform(0, 1 / FPS))  # each read at another point of the camera's period
            sequence = reader.read_latest(1000).sequence if drained else reader.newest()
            ages.append((time.monotonic() - capture.capture_times[sequence]) * 1000)
    finally:
        reader.close()
    return ages


def _refusal_ms(video: Path, repeats: int) -> list[float]:
    """From the last frame's capture to the first StaleFrameError, a camera that stopped."""
    delays = []
    for _ in range(repeats):
        capture = LiveVideoCapture(video, queue=QUEUE)
        with OpenCvCamera(capture) as camera:
            bound_ms = (camera.period_s + MARGIN_S) * 1000
            time.sleep(0.3)
            capture.stop_delivering()
            last = camera.read_latest(bound_ms)
            while True:
                try:
                    last = camera.read_latest(bound_ms)
                except StaleFrameError:
                    delays.append((time.monotonic() - last.captured) * 1000)
                    break
                time.sleep(0.002)
    return delays


def _row(name: str, ages: list[float]) -> str:
    return f"| {name} | {np.median(ages):.0f} | {np.percentile(ages, 95):.0f} | {max(ages):.0f} |"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reads", type=int, default=25)
    parser.add_argument("--every", type=float, default=0.2, help="seconds between the reader's reads")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        video = _video(Path(folder))
        for decode in DECODES_S:
            for drained in (False, True):
                name = f"{'OpenCvCamera (drains)' if drained else 'plain read() loop'}, decode {decode * 1000:.0f} ms"
                ages = _ages_ms(video, decode, args.reads, args.every, drained)
                rows.append(_row(name, ages))
                print(rows[-1], flush=True)
        refusals = _refusal_ms(video, 5)
    period_ms = 1000 / FPS
    body = "\n".join([
        f"`python bench/bench_camera_latency.py --reads {args.reads} --every {args.every}` on {machine()}. A live camera "
        f"at {FPS:g} fps (period {period_ms:.0f} ms) with a driver queue of {QUEUE} frames "
        "(`LiveVideoCapture`, drivers/cameras/live_video.py); a reader asking every "
        f"{args.every * 1000:.0f} ms plus up to a period (at every phase of the camera's). Age: from the frame's capture to the reader having it (ms), {args.reads} reads.",
        "",
        "| reader | median | p95 | max |",
        "|---|---|---|---|",
        *rows,
        "",
        f"The bound `OpenCvCamera` is held to (tests/drivers/cameras/test_opencv_camera.py): one period plus the "
        f"decode (two decodes where a decode is slower than a period) plus {MARGIN_S * 1000:.0f} ms. A camera that stops delivering, `read_latest(period + "
        f"{MARGIN_S * 1000:.0f} ms)`: refused {np.median(refusals):.0f} ms (median, max {max(refusals):.0f}) after its "
        f"last frame was captured, over {len(refusals)} stops.",
    ])
    write_section("Camera frame age", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
