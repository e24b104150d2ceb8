"""Render a screenshot of a Rerun ``.rrd`` recording with the Rerun viewer, headless.

Usage::

    python bench/screenshot_recording.py RECORDING.rrd OUT.png [--size 1600x900] [--timeout 180]
                                         [--time last|first|N]

What it does: starts the viewer that ships with the ``rerun-sdk`` wheel (``rerun --headless``,
no window, driven by an offscreen egui harness) on a free localhost port, opens the recording
through ``rerun.experimental.ViewerClient``, waits until the viewer reports nothing left to load,
puts the time cursor on the last (or first) time of the active timeline, paused, then takes
screenshots until two in a row are identical (so camera fit-animations, on-demand chunk
fetches and start-up toasts have settled) and writes that PNG atomically
(``lfp_baxter.core.atomic_files``). The recording's own blueprint (layout, views, collapsed panels) is used;
without one the viewer's heuristic layout is shown.

Needs a Vulkan driver for wgpu. On a headless CPU-only Debian 12 box that is Mesa's lavapipe::

    apt-get install --no-install-recommends mesa-vulkan-drivers libvulkan1

(The GL backend, Mesa llvmpipe via EGL, is found by the viewer but fails with
"Failed to get render context" in rerun 0.41, so Vulkan it is.)

Timing (rerun-sdk 0.41.0, lavapipe, 1600x1000): 5-7 s wall per PNG on this project's 2-core
machine, for a recording of a few MB (viewer start ~0.3 s, each screenshot ~1 s).

Caveats: the viewer opens a local .rrd through its "viewer catalog" and fetches chunks on
demand, so "nothing loading" means the index is in; the data for the shown time arrives
afterwards, which the wait-until-two-identical-screenshots loop covers (no API reports it).
The top bar shows "Software rasterizer" / "Docker" badges. ``rerun --headless --screenshot-to``
also works but shoots while playback runs (cursor somewhere mid-recording) at 2x pixels.

The PNG has as many pixels as ``--size`` (1 pixel per point). Exit status: 0 on success,
2 if the viewer cannot start or render here (message on stderr), 3 on timeout.
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

from lfp_baxter.core.atomic_files import write_bytes_atomic


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _fail(code: int, msg: str, log_path: str | None = None) -> None:
    if log_path and os.path.exists(log_path):
        with open(log_path, errors="replace") as f:
            text = re.sub(r"\x1b\[[0-9;]*m", "", f.read())
        lines = [
            ln
            for ln in text.splitlines()
            if ln.strip() and not re.match(r"\s*(\d+: |at )", ln)
        ]
        msg += "\n--- viewer log (tail) ---\n" + "\n".join(lines[-15:])
    print(f"screenshot_recording: {msg}", file=sys.stderr)
    sys.exit(code)


def screenshot(rrd: str, out: str, size: str, timeout: float, when: str) -> float:
    import rerun_cli
    from rerun.experimental import ViewerClient

    t0 = time.monotonic()
    deadline = t0 + timeout
    exe = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    port = _free_port()
    fd, log_path = tempfile.mkstemp(prefix="rerun_viewer_", suffix=".log")
    env = dict(os.environ)
    env.setdefault("RUST_LOG", "warn")
    env.setdefault("XDG_RUNTIME_DIR", tempfile.gettempdir())
    with os.fdopen(fd, "w") as log:
        proc = subprocess.Popen(
            [
                exe,
                "--headless",
                "--window-size",
                size,
                "--bind",
                "127.0.0.1",
                "--port",
                str(port),
                "--hide-welcome-screen",
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
        )
    try:
        client = None
        # Wait for the gRPC server; notice a crash (e.g. no graphics adapter).
        while client is None:
            if proc.poll() is not None:
                _fail(
                    2,
                    f"viewer exited with code {proc.returncode} before serving; it cannot render "
                    "here (needs a Vulkan driver: apt-get install mesa-vulkan-drivers)",
                    log_path,
                )
            if time.monotonic() > deadline:
                _fail(3, "timed out waiting for the viewer to start", log_path)
            try:
                c = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                c.get_state()
                client = c
            except Exception:  # noqa: BLE001 - not serving yet
                time.sleep(0.2)

        client.open(os.path.abspath(rrd))
        # `open` waits <=10 s; poll until the viewer says nothing is loading any more.
        while True:
            state = client.get_state()
            rec = next(
                (r for r in state.recordings if r.store_id == state.active_recording),
                None,
            )
            if not state.loading and rec is not None and rec.timelines:
                break
            if proc.poll() is not None:
                _fail(
                    2, f"viewer died while loading (code {proc.returncode})", log_path
                )
            if time.monotonic() > deadline:
                _fail(
                    3,
                    f"timed out loading {rrd} (still loading: {state.loading})",
                    log_path,
                )
            time.sleep(0.25)

        # The viewer starts out playing from the start; pin the cursor instead.
        tl = next(
            (t for t in rec.timelines if t.name == rec.current_timeline),
            rec.timelines[0],
        )
        # `or 0`: the viewer's JSON omits a bound that is zero.
        if when.isdigit():  # a given time (a step on the step timeline)
            t = int(when)
        else:
            t = int((tl.end if when == "last" else tl.start) or 0)
        if tl.time_type == "sequence":
            client.set_time(tl.name, sequence=t, play_state="paused")
        elif tl.time_type == "duration":
            client.set_time(
                tl.name, duration=np.timedelta64(t, "ns"), play_state="paused"
            )
        else:
            client.set_time(
                tl.name, timestamp=np.datetime64(t, "ns"), play_state="paused"
            )

        prev = None
        # Screenshot until two consecutive frames are identical.
        while True:
            png = client.take_screenshot()
            if png and png == prev:
                break
            if proc.poll() is not None:
                _fail(
                    2, f"viewer died while rendering (code {proc.returncode})", log_path
                )
            if time.monotonic() > deadline:
                if not png:
                    _fail(3, "timed out: viewer returned no screenshot", log_path)
                print(
                    "screenshot_recording: warning: view never settled; writing last frame",
                    file=sys.stderr,
                )
                break
            prev = png
            time.sleep(0.5)

        write_bytes_atomic(out, png)
        return time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        os.unlink(log_path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="path to a .rrd file")
    ap.add_argument("out", help="PNG path to write")
    ap.add_argument(
        "--size",
        default="1600x900",
        help="viewer size in points, WxH (default 1600x900)",
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=180.0,
        help="overall limit in seconds (default 180)",
    )
    ap.add_argument(
        "--time",
        dest="when",
        default="last",
        help="pause the time cursor at the last or first time of the active timeline, or at this "
        "number on it (a step on the step timeline); default last",
    )
    a = ap.parse_args()
    if a.when not in ("last", "first") and not a.when.isdigit():
        _fail(2, f"--time must be last, first or a whole number, got {a.when!r}")
    if not os.path.isfile(a.recording):
        _fail(2, f"no such file: {a.recording}")
    dt = screenshot(a.recording, a.out, a.size, a.timeout, a.when)
    print(f"wrote {a.out} in {dt:.1f} s")


if __name__ == "__main__":
    main()
