"""How the ``lfp`` command behaves as a command: its version, its exit codes, one line instead of a
traceback (``--debug`` for it), Ctrl-C, closed sets, ``-q`` / ``-v``, the examples in every help,
``robustness --task FILE`` and ``view --web``. The slow cases (a robot that is not there waits
its connect timeout) run as real ``lfp`` processes side by side, in one module fixture."""

from __future__ import annotations

import json
import shlex
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
from importlib.metadata import version
from pathlib import Path

import pytest

from lfp_baxter.lfp.app.cli import build_parser, main
from lfp_baxter.lfp.app.cli.examples import EXAMPLES
from lfp_baxter.lfp.app.cli.exit_codes import BAD_INPUT, FAILED, INTERRUPTED, ROBOT_FAULT

ROOT = Path(__file__).resolve().parents[3]
MODELS = ROOT / "docs" / "results" / "models"  # the reference run's checkpoints, shipped
TASK = """\
    name = "row-zero-left"
    [[rule]]
    x = [1, 14]
    y = [0, 0]
    move = "left"
    [goal]
    cells = [[0, 0]]
    [evaluation]
    starts = [[3, 0], [5, 0]]
    [demonstrations]
    train = [[4, 0]]
    val = [[2, 0]]
    """


def _lfp(*args: str, **kwargs) -> subprocess.Popen:
    # SIGINT as a terminal's Ctrl-C sends it, whatever this test process ignores
    return subprocess.Popen([sys.executable, "-m", "lfp_baxter.lfp.app.cli", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """``lfp collect`` (resumable) interrupted with SIGINT while it waits for its bridge: the test
    listens where the bridge should be, and a connection there says that the command is past its
    imports and waiting. Started by the first test, so it runs beside the others."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(90)
    out = tmp_path_factory.mktemp("interrupted")
    run = _lfp("collect", "--out", str(out / "data"), "--driver", f"zenoh://127.0.0.1:{listener.getsockname()[1]}/baxter")
    yield listener, run
    listener.close()
    if run.poll() is None:
        run.kill()


@pytest.fixture(scope="module")
def fast_failing_bridge(tmp_path_factory) -> str:
    """A driver spec whose Zenoh session fails at once (client mode, nothing at the port) rather
    than after the 5 s wait for a bridge's token: the same NotConnectedError, sooner."""
    config = tmp_path_factory.mktemp("zenoh") / "client.json5"
    port = _free_port()
    config.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"],
                                                                "timeout_ms": {"client": 0},
                                                                "exit_on_failure": {"client": True}},
                                  "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
    return f"zenoh://127.0.0.1:{port}/baxter?config={config}"


def _one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr
    return lines[-1]


def test_a_robot_that_is_not_there_ends_evaluate_in_one_line_and_exit_3(interrupted, fast_failing_bridge, tmp_path,
                                                                       capsys):
    # As a user's `--driver zenoh://127.0.0.1:1/baxter` (which fails the same way after its 5 s
    # wait for a token): the models are read first, then the robot is not there.
    code = main(["evaluate", "--models", str(MODELS), "--out", str(tmp_path), "--task", "pushpull", "--mode", "single",
                 "--driver", fast_failing_bridge, "-q"])
    assert code == ROBOT_FAULT
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("lfp evaluate: error: cannot open a Zenoh session for robot 'baxter' at tcp/127.0.0.1:")
    assert "Unable to connect" in line


def test_robustness_takes_a_task_file_and_its_starts(fast_failing_bridge, tmp_path, capsys):
    task = tmp_path / "row.toml"
    task.write_text(textwrap.dedent(TASK))
    assert main(["robustness", "--models", str(MODELS), "--out", str(tmp_path / "rob"), "--task", str(task),
                 "--mode", "single", "--perturb", "none", "--driver", fast_failing_bridge, "-q"]) == 0
    groups = json.loads((tmp_path / "rob" / "results.json").read_text())["groups"]
    # the robot never started, so the group is a failure, but of the file's task, on its starts
    assert list(groups) == ["none/row-zero-left/single"]
    assert groups["none/row-zero-left/single"]["starts"] == [[3, 0], [5, 0]]
    assert "NotConnectedError: cannot open a Zenoh session" in groups["none/row-zero-left/single"]["error"]
    assert capsys.readouterr().err == ""  # -q: no progress lines
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[goal]\ncells = [[20, 0]]\n')
    assert main(["robustness", "--models", str(MODELS), "--out", str(tmp_path / "rob2"), "--task", str(bad)]) == BAD_INPUT
    assert str(bad) in capsys.readouterr().err and not (tmp_path / "rob2").exists()  # refused before any work


def test_ctrl_c_ends_in_one_line_saying_a_rerun_resumes_and_exit_130(interrupted):
    listener, run = interrupted
    connection, _ = listener.accept()  # the command waits for its bridge now
    time.sleep(0.3)
    run.send_signal(signal.SIGINT)
    code, (_, err) = run.wait(timeout=60), run.communicate()
    connection.close()
    assert code == INTERRUPTED, err
    assert _one_line(err) == "lfp collect: interrupted; rerun to resume"


def test_a_file_that_is_not_a_recording_is_named_in_one_line_exit_2(tmp_path, capsys):
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording\n")
    assert main(["view", str(text), "--summary"]) == BAD_INPUT
    err = capsys.readouterr().err
    assert _one_line(err).startswith(f"lfp view: error: {text} is not a Rerun recording")
    assert main(["--debug", "view", str(text)]) == BAD_INPUT  # --debug: the traceback as well, same code
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_an_unexpected_error_names_its_class_and_exits_1(tmp_path, capsys, monkeypatch):
    import lfp_baxter.lfp.app.cli.view

    def broken(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(lfp_baxter.lfp.app.cli.view, "run", broken)  # a bug in a command, as main meets it
    assert main(["view", str(tmp_path / "x.rrd")]) == FAILED
    assert _one_line(capsys.readouterr().err) == ("lfp view: error: ZeroDivisionError: division by zero "
                                                  "(an unexpected error; --debug for the traceback)")


def test_version_is_the_installed_packages(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"lfp {version('lfp-baxter')}"


def test_closed_sets_are_refused_by_argparse_naming_the_choices(tmp_path, capsys):
    for command in ("evaluate", "robustness"):
        with pytest.raises(SystemExit) as exit_:
            main([command, "--models", str(tmp_path), "--out", str(tmp_path / "o"), "--metric", "mse-minus"])
        assert exit_.value.code == BAD_INPUT
        assert "invalid choice: 'mse-minus' (choose from 'mse', 'mse-minus-change'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", "--models", str(tmp_path), "--out", str(tmp_path / "o"), "--threads", "0"])
    assert "argument --threads: must be a whole number of at least 1, got '0'" in capsys.readouterr().err
    assert main(["evaluate", "--models", str(tmp_path), "--out", str(tmp_path / "o"), "--device", "gpu"]) == BAD_INPUT
    assert "--device must be cpu or cuda[:N], got 'gpu'" in capsys.readouterr().err


def test_quiet_and_verbose_go_before_or_after_the_command(tmp_path):
    import logging

    from lfp_baxter.lfp.app.cli import _configure_output

    common = ["--models", str(tmp_path), "--out", str(tmp_path / "o")]
    for argv in (["-q", "evaluate", *common], ["evaluate", *common, "-q"]):
        args = build_parser().parse_args(argv)
        _configure_output(args)
        assert args.quiet and args.no_progress and logging.getLogger().level == logging.ERROR
    for argv in (["-v", "robustness", *common], ["robustness", *common, "-v"]):
        args = build_parser().parse_args(argv)
        _configure_output(args)
        assert args.verbose == 1 and not args.no_progress and logging.getLogger().level == logging.INFO
    logging.getLogger().setLevel(logging.WARNING)
    assert not build_parser().parse_args(["evaluate", *common]).no_progress
    with pytest.raises(SystemExit):
        build_parser().parse_args(["-q", "-v", "evaluate", *common])


def test_every_command_ends_its_help_with_examples_that_parse(capsys):
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert set(EXAMPLES) <= set(commands)
    for name, command in commands.items():  # a new command needs its examples (here or in its module)
        assert command.epilog.startswith("examples:\n") and "exit codes:" in command.epilog
        for _, line in EXAMPLES.get(name, ()):
            words = shlex.split(line)
            assert words[:2] == ["lfp", name]
            parsed = parser.parse_args(words[1:])  # SystemExit (2) for an option that is not there
            assert parsed.command == name
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    assert "examples:\n  # the shipped reference models" in capsys.readouterr().out


def test_view_web_serves_reruns_web_viewer_and_the_recording(tmp_path):
    import rerun as rr

    recording = tmp_path / "small.rrd"
    stream = rr.RecordingStream("lfp-test")
    stream.save(recording)
    stream.log("points", rr.Points2D([[0, 0], [1, 1]]))
    stream.flush()
    stream.disconnect()
    web, grpc = _free_port(), _free_port()
    server = _lfp("view", str(recording), "--web", "--web-port", str(web), "--grpc-port", str(grpc))
    try:
        line = server.stdout.readline()  # printed once both ports listen
        url = f"http://localhost:{web}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy"
        assert line.strip() == f"lfp view: serving {recording} to Rerun's web viewer; open {url}"
        page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10).read().decode()
        assert "Rerun SDK-bundled web viewer" in page and "re_viewer" in page
        # the recording's gRPC server answers HTTP/2 (it refuses a plain HTTP/1 GET, but it is there)
        with socket.create_connection(("127.0.0.1", grpc), timeout=5) as s:
            s.sendall(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n\x00\x00\x00\x04\x00\x00\x00\x00\x00")
            assert s.recv(9)[3] == 0x04  # the server's own SETTINGS frame: an HTTP/2 server (gRPC)
        server.send_signal(signal.SIGINT)
        assert server.wait(timeout=15) == 0
        assert "lfp view: stopped" in server.stderr.read()
        with pytest.raises(OSError):  # the viewer went with it
            socket.create_connection(("127.0.0.1", web), timeout=1).close()
    finally:
        if server.poll() is None:
            server.kill()


def test_lfp_bridge_refuses_a_robot_the_catalogue_lacks_or_the_baxter_backend_cannot_serve(capsys):
    assert main(["bridge", "--robot", "atlas", "--port", "1"]) == BAD_INPUT  # before anything is opened
    assert "unknown robot 'atlas'; the catalogue" in capsys.readouterr().err
    assert main(["bridge", "--backend", "baxter", "--robot", "panda", "--port", "1"]) == BAD_INPUT
    assert "--backend baxter serves the baxter only" in capsys.readouterr().err


def test_lfp_bridge_so101_options_are_refused_where_they_do_not_belong(capsys, tmp_path):
    assert main(["bridge", "--serial", "/dev/ttyACM0", "--port", "1"]) == BAD_INPUT
    assert "--serial: for --backend so101, not sim" in capsys.readouterr().err
    assert main(["bridge", "--backend", "so101", "--robot", "panda", "--port", "1"]) == BAD_INPUT
    assert "--backend so101 serves the so101 only" in capsys.readouterr().err
    missing_envelope = str(tmp_path / "none.toml")
    assert main(["bridge", "--backend", "so101", "--stand-in", "--envelope", missing_envelope, "--port", "1"]) == BAD_INPUT
    assert "none.toml" in capsys.readouterr().err  # before the stand-in starts
    assert main(["bridge", "--backend", "so101", "--no-envelope", "--port", "1"]) == BAD_INPUT
    assert "--serial PORT" in capsys.readouterr().err
    missing = str(tmp_path / "ttyNONE")
    assert main(["bridge", "--backend", "so101", "--no-envelope", "--serial", missing, "--calibration",
                 str(tmp_path / "c.json"), "--port", "1"]) == BAD_INPUT
    assert "no such port" in capsys.readouterr().err
