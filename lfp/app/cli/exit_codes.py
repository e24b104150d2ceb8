"""The ``lfp`` command's exit codes, in one place, and which error gives which.

A script (a CI job, a sweep over robots) can tell from the code alone whether to fix its
input, retry on another robot, or look at a result:

* ``0`` ok;
* ``1`` the command ran and something failed: a check (``lfp bridge-check``), a worker, every
  robot of a fleet, or an error nothing expected (a bug: one line names its class; ``--debug``
  shows the traceback);
* ``2`` bad input: an option, a file or a folder that cannot be used (argparse's own errors are 2
  too), found before any work where it can be;
* ``3`` a robot fault: the robot side failed (:class:`lfp_baxter.core.errors.DriverError`: the bridge is not
  there or went away, it timed out, sent stale frames, refused or could not carry out a motion);
* ``130`` interrupted (Ctrl-C, SIGINT; 128 + the signal's number, as shells report it). The
  commands in :data:`RESUMABLE` keep what they finished: running them again goes on from there.
  A server (``bridge``, ``baxter-sim``, ``view --web``) stopped with Ctrl-C ends with 0: that is
  how one stops it.
"""

from __future__ import annotations

__all__ = ["BAD_INPUT", "EPILOG", "FAILED", "command_epilog", "INTERRUPTED", "OK", "RESUMABLE", "ROBOT_FAULT", "code_for",
           "interrupted_message"]

OK = 0
FAILED = 1
BAD_INPUT = 2
ROBOT_FAULT = 3
INTERRUPTED = 130

#: The commands that a rerun resumes: ``collect`` keeps complete episodes, ``train`` keeps the
#: checkpoints that fit what is asked, ``evaluate`` keeps the finished starts of a log whose
#: spec matches (lfp/evaluation/resume.py), ``robustness`` keeps finished groups in results.json,
#: ``reproduce`` keeps data and checkpoints.
RESUMABLE = frozenset({"collect", "train", "evaluate", "robustness", "reproduce"})

EPILOG = """\
exit codes:
  0    ok
  1    something failed: a check (bridge-check), a worker, every robot of a fleet, or an
       unexpected error (one line names it; --debug shows the traceback)
  2    bad input: an option, file or folder that cannot be used
  3    a robot fault: the bridge is not there or went away, a timeout, stale frames, a refused
       or failed motion (core/errors.py)
  130  interrupted (Ctrl-C); collect, train, robustness and reproduce keep what they finished:
       rerun the same command to resume"""


def command_epilog(command: str) -> str:
    """The exit codes, briefly, at the end of one command's help (``lfp --help`` says more)."""
    resume = "; rerun to resume" if command in RESUMABLE else ""
    return (f"exit codes: 0 ok, 1 failed, 2 bad input, 3 a robot fault, 130 interrupted{resume} "
            "(lfp --help says more)")


def code_for(error: BaseException) -> int:
    """The exit code of an error that ended a command (see the module's docstring)."""
    from lfp_baxter.core.errors import DriverError

    if isinstance(error, KeyboardInterrupt):
        return INTERRUPTED
    if isinstance(error, DriverError):  # before ValueError: a refused command is one too
        return ROBOT_FAULT
    if isinstance(error, (ValueError, KeyError, FileNotFoundError, NotADirectoryError, IsADirectoryError)):
        return BAD_INPUT
    return FAILED


def interrupted_message(command: str) -> str:
    """The one line an interrupted command ends with; "rerun to resume" only where a rerun does."""
    return f"lfp {command}: interrupted" + ("; rerun to resume" if command in RESUMABLE else "")
