"""What the commands share: the checks of their options before any work, and their help texts."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

__all__ = ["DEFAULT_THREADS", "RECORD_HELP", "TASK_HELP", "add_threads_option", "check_device", "check_folder",
           "non_negative_int", "positive_int", "tasks", "tcp_port"]

RECORD_HELP = ("write a Rerun recording of the loop to FILE.rrd (camera frames, arm removal, predictions, "
               "scores, actions, the arm in 3D); open it with lfp view FILE.rrd")
TASK_HELP = ("a task: movetopos, pushpull, the name of a file under lfp/data/tasks/ (e.g. centre) or a task file's "
             "path (format: lfp/tasks/files.py); given several times, each; default: the paper's two")


#: ``--threads``' default in every command that runs networks: two let the policy's expert and action
#: predictors run side by side (lfp/policy/action_selection.py); every published figure's command gives its own.
DEFAULT_THREADS = 2


def add_threads_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--threads", type=positive_int, default=DEFAULT_THREADS,
                        help=f"torch CPU threads (default {DEFAULT_THREADS})")


def check_folder(path: Path | None, option: str) -> None:
    """Refuse a folder option that names a file (or lies under one), before any work is done."""
    if path is None:
        return
    for existing in (path, *path.parents):
        if existing.exists():
            if not existing.is_dir():
                where = f"{option} {path}" if existing == path else f"{option} {path}: {existing}"
                raise ValueError(f"{where} is a file, not a folder")
            return


def tasks(given: list[str] | None):
    """The tasks ``--task`` names (names, or task files' paths; "all" or none: the paper's two);
    a bad task file fails here, naming its line."""
    from lfp_baxter.lfp.tasks.catalogue import TASKS, get_task

    if not given or given == ["all"]:
        return list(TASKS.values())
    return [get_task(t) for t in given]


_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


def check_device(device: str) -> None:
    """Refuse a ``--device`` that is neither the CPU nor an available CUDA device."""
    if not _DEVICE.fullmatch(device):
        raise ValueError(f"--device must be cpu or cuda[:N], got {device!r}")
    if device == "cpu":
        return
    import torch

    if not torch.cuda.is_available():
        raise ValueError(f"--device {device}: no CUDA device is available here")
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise ValueError(f"--device {device}: there are {torch.cuda.device_count()} CUDA devices here "
                         f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")


def positive_int(text: str) -> int:
    """An option's type: a whole number >= 1 (``--threads``, ``--max-steps``, ``--jobs``, ``--epochs``)."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number of at least 1, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An option's type: a whole number >= 0 (``--sample``: 0 is all the starts)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number of at least 0, got {text!r}")
    return value


def tcp_port(text: str) -> int:
    """An option's type: a TCP port, 1 to 65535."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be a TCP port, 1 to 65535, got {text!r}")
    return port


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
