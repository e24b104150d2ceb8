"""``lfp view``: open a Rerun recording in the viewer, summarise it where there is no display, or
(``--web``) serve Rerun's web viewer with it, for a browser on another machine."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lfp_baxter.lfp.app.cli.common import tcp_port

__all__ = ["RRD_MAGIC", "add_parser", "check_recording", "run", "web_viewer_url"]

RRD_MAGIC = b"RRF"  # an .rrd file's first bytes (then the format's version: RRF2 for rerun-sdk 0.41)


def add_parser(sub) -> None:
    v = sub.add_parser("view", help="open a Rerun recording in the viewer (or summarise it where there is none; "
                                    "--web: serve it to a browser)")
    v.add_argument("recording", type=Path, metavar="FILE.rrd")
    v.add_argument("--summary", action="store_true", help="print the entities and rows instead of opening a viewer")
    v.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer over HTTP and the recording over gRPC (a headless machine: open the "
                        "printed URL in a browser elsewhere); Ctrl-C stops it")
    v.add_argument("--web-port", type=tcp_port, default=9090, help="--web: the web viewer's HTTP port (default 9090)")
    v.add_argument("--grpc-port", type=tcp_port, default=9876,
                   help="--web: the port the recording is served on, which the browser connects to (default 9876)")
    v.add_argument("--bind", default="127.0.0.1",
                   help="--web: the address to listen on (default 127.0.0.1: reach it through ssh -L WEB:localhost:WEB "
                        "-L GRPC:localhost:GRPC; 0.0.0.0: every interface, anyone on the network)")
    v.set_defaults(func=run)


def check_recording(path: Path) -> None:
    """Refuse, naming it, a path that is not a Rerun recording (before any viewer starts)."""
    if not path.is_file():
        raise ValueError(f"no recording at {path}")
    with open(path, "rb") as file:
        head = file.read(len(RRD_MAGIC))
    if head != RRD_MAGIC:
        raise ValueError(f"{path} is not a Rerun recording (an .rrd file starts with {RRD_MAGIC.decode()}; "
                         f"this one with {head!r}); recordings come from --record FILE.rrd")


def _viewer() -> str:
    import shutil

    beside = Path(sys.executable).with_name("rerun")  # the venv's, of the pinned rerun-sdk
    return str(beside) if beside.exists() else (shutil.which("rerun") or str(beside))


def _rerun_binary() -> str:
    """The rerun executable itself: the ``rerun`` script is a Python wrapper that runs it as a child,
    which stopping the wrapper would leave behind, serving."""
    try:
        import rerun_cli
    except ImportError:
        return _viewer()
    binary = Path(rerun_cli.__file__).with_name("rerun")
    return str(binary) if binary.exists() else _viewer()


def run(args: argparse.Namespace) -> int:
    import os
    import subprocess

    from lfp_baxter.core.recording import summarise_recording

    check_recording(args.recording)
    if args.web:
        return serve_web(args.recording, args.web_port, args.grpc_port, args.bind, verbose=args.verbose > 0)
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"
    viewer = _viewer()
    if not args.summary and has_display and Path(viewer).exists():
        return subprocess.run([viewer, str(args.recording)], check=False).returncode
    try:
        summary = summarise_recording(args.recording)
    except RuntimeError as error:  # a damaged file, or one of a newer format than this rerun-sdk reads
        raise ValueError(f"cannot read the recording {args.recording}: {error}") from None
    for entity, entry in summary.items():
        kind = "static" if entry["static"] else ", ".join(entry["timelines"])
        print(f"{entity:60s} {entry['rows']:8d} rows  {kind}")
    if not args.summary:
        print(f"lfp view: no display here; lfp view --web {args.recording} serves it to a browser, or copy it to a "
              f"machine with one and run `rerun {args.recording.name}` (pip install rerun-sdk==0.41.0)", file=sys.stderr)
    return 0


def web_viewer_url(host: str, web_port: int, grpc_port: int) -> str:
    """The address that opens the web viewer on the recording served at ``grpc_port``."""
    from urllib.parse import quote

    return f"http://{host}:{web_port}/?url={quote(f'rerun+http://{host}:{grpc_port}/proxy', safe='')}"


def serve_web(recording: Path, web_port: int, grpc_port: int, bind: str, verbose: bool = False,
              start_timeout_s: float = 60.0) -> int:
    """``rerun --serve-web FILE`` (the viewer bundled with rerun-sdk): the recording over gRPC on
    ``grpc_port``, the web viewer over HTTP on ``web_port``, both on ``bind``. Prints the URL once
    both listen; serves until Ctrl-C or SIGTERM, which stop it (exit 0)."""
    import os
    import signal
    import socket
    import subprocess
    import time

    if web_port == grpc_port:
        raise ValueError(f"--web-port and --grpc-port must differ, both are {web_port}")
    for option, port in (("--web-port", web_port), ("--grpc-port", grpc_port)):
        with socket.socket() as probe:  # a port in use fails here, naming the option, not in rerun's log
            try:
                probe.bind((bind, port))
            except OSError as error:
                raise ValueError(f"{option} {port}: cannot listen on {bind}:{port} ({error.strerror or error})") from None
    env = dict(os.environ)
    if not verbose:
        env.setdefault("RUST_LOG", "warn")  # rerun's INFO lines would repeat what is printed here
    command = [_rerun_binary(), "--serve-web", str(recording), "--port", str(grpc_port),
               "--web-viewer-port", str(web_port), "--bind", bind]
    server = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL)

    def stop(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop) if _main_thread() else None
    try:
        everywhere, loopback = bind in ("0.0.0.0", "::"), bind in ("127.0.0.1", "localhost", "::1")
        host = "127.0.0.1" if everywhere or bind == "localhost" else bind  # where this process checks it listens
        deadline = time.monotonic() + start_timeout_s
        while not all(_listening(host, port) for port in (web_port, grpc_port)):
            if server.poll() is not None:
                print(f"lfp view: error: rerun --serve-web exited with {server.returncode} before serving",
                      file=sys.stderr)
                return 1
            if time.monotonic() > deadline:
                print(f"lfp view: error: rerun --serve-web did not listen within {start_timeout_s:.0f} s",
                      file=sys.stderr)
                return 1
            time.sleep(0.1)
        shown = socket.gethostname() if everywhere else "localhost" if loopback else bind
        print(f"lfp view: serving {recording} to Rerun's web viewer; open {web_viewer_url(shown, web_port, grpc_port)}",
              flush=True)
        if loopback:
            print(f"lfp view: from another machine: ssh -L {web_port}:localhost:{web_port} "
                  f"-L {grpc_port}:localhost:{grpc_port} THIS-HOST, then open that URL; Ctrl-C stops",
                  file=sys.stderr, flush=True)
        code = server.wait()
        if code != 0:
            print(f"lfp view: error: rerun --serve-web exited with {code}", file=sys.stderr)
            return 1
        return 0
    except KeyboardInterrupt:  # how one stops a server: not an error
        print("lfp view: stopped", file=sys.stderr, flush=True)
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if server.poll() is None:
            server.terminate()
            try:
                server.wait(timeout=5)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _listening(host: str, port: int) -> bool:
    import socket

    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False
