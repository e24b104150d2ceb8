"""The ``lfp`` command line: ``collect``, ``train``, ``evaluate``, ``reproduce``, ``calibrate``,
``robustness``, ``bridge``, ``bridge-check``, ``baxter-sim`` and ``view``, one module per group of commands.

Each command imports what it needs when it runs (the backends through :mod:`lfp_baxter.lfp.app.backends`):
importing this package loads neither torch nor a simulator.

How every command ends is decided here, once (:mod:`lfp_baxter.lfp.app.cli.exit_codes`): an error becomes one
line on stderr and an exit code, never a traceback unless ``--debug`` asks for it. ``-q`` and
``-v`` (before or after the command's name) set how much is said on the way.
"""

from __future__ import annotations

import argparse
import logging
import sys

from lfp_baxter.lfp.app.cli import collect, dataset, evaluate, reproduce, robot, train, view
from lfp_baxter.lfp.app.cli.collect import randomised_rooms
from lfp_baxter.lfp.app.cli.examples import epilog
from lfp_baxter.lfp.app.cli.exit_codes import BAD_INPUT, EPILOG, FAILED, OK, code_for, command_epilog, interrupted_message

__all__ = ["build_parser", "main", "randomised_rooms", "version"]


def version() -> str:
    """The installed package's version; where it is not installed (run from a checkout), pyproject.toml's."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("lfp-baxter")
    except PackageNotFoundError:
        import tomllib
        from pathlib import Path

        pyproject = Path(__file__).resolve().parents[3] / "pyproject.toml"
        return tomllib.loads(pyproject.read_text())["project"]["version"]


def _add_output_options(parser: argparse.ArgumentParser, default) -> None:
    """``--debug``, ``-q``, ``-v``: on the top parser with their defaults, on every command's with
    none (argparse.SUPPRESS), so that given after the command they are not reset by its defaults."""
    pick = (lambda value: value) if default is None else (lambda value: default)
    parser.add_argument("--debug", action="store_true", default=pick(False),
                        help="show the traceback of an error (and Python's logging at DEBUG)")
    loudness = parser.add_mutually_exclusive_group()
    loudness.add_argument("-q", "--quiet", action="store_true", default=pick(False),
                          help="no progress: only results and errors (as --no-progress, and warnings hidden)")
    loudness.add_argument("-v", "--verbose", action="count", default=pick(0),
                          help="more detail: the drivers' and bridges' log at INFO (-vv: DEBUG), servers' own output")


def build_parser(experimental: bool = False) -> argparse.ArgumentParser:
    """``lfp``'s parser; ``experimental``: with the options only an ablation uses
    (lfp_baxter.lfp.experimental.options; ``python -m lfp_baxter.lfp.app.cli.experimental``)."""
    parser = argparse.ArgumentParser(prog="lfp" if not experimental else "python -m lfp_baxter.lfp.app.cli.experimental", description="Learning from Prediction on a Baxter",
                                     epilog=EPILOG + "\n\nlfp COMMAND --help shows the command's options and examples.",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"lfp {version()}")
    _add_output_options(parser, None)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    collect.add_parser(sub)
    train.add_parser(sub, experimental)
    evaluate.add_evaluate_parser(sub, experimental)
    reproduce.add_parser(sub)
    robot.add_calibrate_parser(sub)
    evaluate.add_robustness_parser(sub, experimental)
    robot.add_bridge_parser(sub)
    robot.add_bridge_check_parser(sub)
    robot.add_baxter_sim_parser(sub)
    view.add_parser(sub)
    dataset.add_parsers(sub)
    for name, command in sub.choices.items():
        _add_output_options(command, argparse.SUPPRESS)
        command.formatter_class = argparse.RawDescriptionHelpFormatter  # the examples keep their lines
        # the examples of lfp/app/cli/examples.py, else those the command's module gave it
        command.epilog = "\n\n".join(filter(None, (epilog(name) or command.epilog, command_epilog(name))))
    return parser


def _configure_output(args: argparse.Namespace) -> None:
    """-q: no progress bars (each command's ``--no-progress``) and only errors from the logs;
    -v / -vv: the logs at INFO / DEBUG."""
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
    level = (logging.DEBUG if args.debug or args.verbose > 1 else logging.INFO if args.verbose
             else logging.ERROR if args.quiet else logging.WARNING)
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    logging.getLogger().setLevel(level)


def main(argv: list[str] | None = None, experimental: bool = False) -> int:
    args = build_parser(experimental).parse_args(argv)
    level = logging.getLogger().level
    _configure_output(args)
    try:
        return _run(args)
    finally:
        logging.getLogger().setLevel(level)  # a command run in-process (a test, a sweep) leaves it as it was


def _run(args: argparse.Namespace) -> int:
    try:
        code = args.func(args)
        return OK if code is None else code
    except (KeyboardInterrupt, Exception) as error:  # noqa: BLE001 - every error ends in one line and its exit code
        if args.debug:
            import traceback

            traceback.print_exc()
        print(interrupted_message(args.command) if isinstance(error, KeyboardInterrupt)
              else f"lfp {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return code_for(error)


def _one_line(error: BaseException) -> str:
    """The error's message: a driver fault or bad input by its message (it names the problem), on
    one line; anything else by its class too, since it is a bug to report."""
    text = str(error.args[0]) if isinstance(error, KeyError) and error.args else str(error)
    code = code_for(error)
    if code != BAD_INPUT:  # bad input's messages are written to be read whole (a task file's line, a list)
        text = " ".join(text.split())
    text = text or "(no message)"
    if code == FAILED:
        return f"{type(error).__name__}: {text} (an unexpected error; --debug for the traceback)"
    return text

