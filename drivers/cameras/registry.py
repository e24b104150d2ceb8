"""A camera named by a spec string, for a ``--camera`` option: ``open_camera("usb:0")``.

``usb:N``                 the USB (V4L2) camera with index N (``/dev/videoN``), always its newest frame
                          (its driver's queue drained: ``opencv_camera``)
``video:PATH``            a video file, its frames paced at its frame rate (ends: stale frames)
options after ``?``, joined by ``&``:
``resize=1``              resize every frame to the workspace's camera (``robots/workspace.toml``),
                          or to ``size`` when the caller gives one; without it a camera of another
                          resolution is refused where its frames are used (``CameraOverride``)
``loop=1``                (video) start again at the end
``fps=F``                 (video) pace the frames at F per second instead of the file's rate

``parse_camera_spec`` checks the syntax alone; ``open_camera`` opens it (``DriverError`` for a
device or file that cannot be opened).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.drivers.cameras.camera import Camera
from lfp_baxter.robots.workspace import load_workspace

__all__ = ["CAMERA_FORMS", "CameraSpec", "open_camera", "parse_camera_spec"]

CAMERA_FORMS = ("usb:N", "video:PATH", "...?resize=1", "video:PATH?loop=1&fps=F")
_FLAGS = {"resize", "loop"}


@dataclass(frozen=True)
class CameraSpec:
    kind: str  # "usb" or "video"
    source: int | Path
    resize: bool = False
    loop: bool = False
    fps: float | None = None


def parse_camera_spec(spec: str) -> CameraSpec:
    """The typed spec of a camera string; ValueError naming what is wrong and the known forms."""
    if not isinstance(spec, str):
        raise ValueError(f"a camera spec is a string, got {type(spec).__name__}")
    forms = ", ".join(CAMERA_FORMS)
    kind, colon, rest = spec.partition(":")
    if not colon or kind not in ("usb", "video"):
        raise ValueError(f"unknown camera {spec!r}; expected one of: {forms}")
    where, _, query = rest.partition("?")
    options = {}
    for part in filter(None, query.split("&")):
        key, _, value = part.partition("=")
        options[key] = value
    unknown = sorted(set(options) - _FLAGS - {"fps"})
    if unknown:
        raise ValueError(f"bad camera {spec!r}: unknown option(s) {unknown}; expected {forms}")
    for flag in _FLAGS & set(options):
        if options[flag] not in ("1", "0", "true", "false"):
            raise ValueError(f"bad camera {spec!r}: {flag} is 1 or 0, got {options[flag]!r}")
    flags = {flag: options.get(flag, "0") in ("1", "true") for flag in _FLAGS}
    fps = None
    if "fps" in options:
        try:
            fps = float(options["fps"])
        except ValueError:
            fps = -1.0
        if not fps > 0:
            raise ValueError(f"bad camera {spec!r}: fps must be a positive number, got {options['fps']!r}")
    if kind == "usb":
        if not where.isdigit():
            raise ValueError(f"bad camera {spec!r}: usb:N needs a device index N (0 for /dev/video0)")
        if flags["loop"] or fps is not None:
            raise ValueError(f"bad camera {spec!r}: loop and fps are for video files")
        return CameraSpec("usb", int(where), resize=flags["resize"])
    if not where:
        raise ValueError(f"bad camera {spec!r}: video:PATH needs a file's path")
    return CameraSpec("video", Path(where), resize=flags["resize"], loop=flags["loop"], fps=fps)


def open_camera(spec: str | CameraSpec, size: tuple[int, int] | None = None) -> Camera:
    """The camera ``spec`` names, grabbing. ``size`` (width, height): what ``resize=1`` resizes to
    (default: the workspace's camera)."""
    # Here, not at import: OpenCV is loaded only once a camera is opened (lfp bridge without one
    # never needs it).
    from lfp_baxter.drivers.cameras.opencv_camera import OpenCvCamera

    parsed = spec if isinstance(spec, CameraSpec) else parse_camera_spec(spec)
    target = None
    if parsed.resize:
        if size is None:
            cam = load_workspace().camera
            size = (cam.width, cam.height)
        target = size
    return OpenCvCamera(parsed.source, size=target, loop=parsed.loop, fps=parsed.fps)
