"""What the commands share: the checks of their options before any work, and their help texts."""

from __future__ import annotations

from pathlib import Path

__all__ = ["RECORD_HELP", "TASK_HELP", "check_device", "check_folder", "tasks"]

RECORD_HELP = ("write a Rerun recording of the loop to FILE.rrd (camera frames, arm removal, predictions, "
               "scores, actions, the arm in 3D); open it with lfp view FILE.rrd")
TASK_HELP = ("a task: movetopos, pushpull, the name of a file under lfp/data/tasks/ (e.g. centre) or a task file's "
             "path (format: lfp/task_files.py); given several times, each; default: the paper's two")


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
    from lfp.tasks import TASKS, get_task

    if not given or given == ["all"]:
        return list(TASKS.values())
    return [get_task(t) for t in given]


def check_device(device: str) -> None:
    """Refuse a ``--device`` that is neither the CPU nor an available CUDA device."""
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {device}: no CUDA device is available here")
    if not (device == "cpu" or device.startswith("cuda")):
        raise ValueError(f"--device must be cpu or cuda[:N], got {device!r}")
