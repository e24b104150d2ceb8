"""One ``.rrd`` file and the Rerun stream that writes it.

It is written as ``FILE.rrd.partial`` and renamed to ``FILE.rrd`` when the run ends, in an error
too (a failed run is what one most wants to scrub through). A killed run leaves the ``.partial``,
which Rerun reads up to where it stopped. A path that cannot be written is refused when the
recording is opened, before any work.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr

from lfp_baxter.core.atomic_files import fsync_dir, fsync_file
from lfp_baxter.core.recording.entities import SIM_TIME, STEP, TRAJECTORY


class RecordingError(ValueError):
    """A recording that cannot be written where it was asked for; the message says why."""


def check_recording_path(path: str | Path) -> Path:
    """``path`` as a writable ``.rrd`` destination, else a RecordingError naming the problem.

    Creates missing parent folders and probes the folder with the partial file, so a run that
    could not save its recording fails here, before it starts.
    """
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path} is a folder; give the recording's file name")
    if path.suffix != ".rrd":
        raise RecordingError(f"a recording's file name must end in .rrd, got {str(path)!r}")
    partial = path.with_name(path.name + ".partial")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(partial, "wb"):
            pass
    except OSError as error:
        raise RecordingError(f"cannot write the recording {path}: {error.strerror or error}") from None
    return path


class RecordingFile:
    """One ``.rrd`` file and the stream that writes it; also a context manager.

    ``set_step`` / ``set_sim_time`` move the current time of the calling thread (Rerun keeps it
    per thread); rows logged afterwards carry it. Columns sent in one call (``send_columns``)
    carry the step and trajectory kept here.
    """

    def __init__(self, path: str | Path, application_id: str = "lfp", name: str | None = None,
                 blueprint=None) -> None:
        self.path = check_recording_path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.stream = rr.RecordingStream(application_id)
        try:
            self.stream.save(self.partial, default_blueprint=blueprint)
        except RuntimeError as error:
            raise RecordingError(f"cannot write the recording {self.path}: {error}") from None
        if name:
            self.stream.send_recording_name(name)
        self.step: int | None = None
        self.trajectory: int | None = None
        self._closed = False

    def set_step(self, step: int, trajectory: int | None = None) -> None:
        self.step, self.trajectory = int(step), None if trajectory is None else int(trajectory)
        self.stream.set_time(STEP, sequence=self.step)
        if self.trajectory is not None:
            self.stream.set_time(TRAJECTORY, sequence=self.trajectory)

    def set_sim_time(self, seconds: float) -> None:
        self.stream.set_time(SIM_TIME, duration=float(seconds))

    def step_indexes(self, n: int) -> list[rr.TimeColumn]:
        """The step and trajectory index columns for ``n`` rows sent at once."""
        columns = []
        if self.step is not None:
            columns.append(rr.TimeColumn(STEP, sequence=np.full(n, self.step)))
        if self.trajectory is not None:
            columns.append(rr.TimeColumn(TRAJECTORY, sequence=np.full(n, self.trajectory)))
        return columns

    def close(self) -> None:
        """Flush everything and move the file into place (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self.stream.flush()
        self.stream.disconnect()
        fsync_file(self.partial)  # on disk before it takes the recording's name
        os.replace(self.partial, self.path)
        fsync_dir(self.path.parent)

    def __enter__(self) -> RecordingFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
