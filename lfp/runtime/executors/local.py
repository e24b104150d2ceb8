"""``--executor local`` (the default): today's code, in this process or a fleet's child processes.

:class:`LocalEvaluator` runs one robot's evaluations through one driver opened here by the
application's ``open_driver`` (and a Rerun recording of them with ``record``); several
``--driver`` specs make a :class:`lfp_baxter.lfp.runtime.fleet.Fleet` of child processes.
Nothing here imports Ray.
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.lfp.runtime.fleet_members import DriverOpener

__all__ = ["FleetEvaluator", "LocalEvaluator"]


class LocalEvaluator:
    """One driver in this process, opened at the first evaluation that has starts to run (a
    rerun whose every start is kept opens none). Use as a context manager."""

    def __init__(self, spec: str, calibration: Path | None, record: Path | None = None, title: str = "",
                 metrics: tuple[str, ...] = (), progress: bool = True, *, open_driver: DriverOpener) -> None:
        self.spec, self.calibration, self.record, self.open_driver = spec, calibration, record, open_driver
        self.title, self.metrics, self.progress = title, metrics, progress
        self._stack = ExitStack()
        self.driver = self.recorder = None

    def _open(self) -> None:
        from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder  # rerun-sdk: the optional 'record' extra

        self.recorder = self._stack.enter_context(LoopRecorder.optional(self.record, self.title, self.metrics))
        self.driver = self._stack.enter_context(self.open_driver(self.spec, self.calibration))
        if self.recorder is not None:
            self.recorder.attach(self.driver)

    def evaluate(self, make_policy, task, starts, max_steps: int, jsonl_path: Path):
        if self.driver is None:
            self._open()
        return evaluate(self.driver, make_policy(self.driver, task), task, starts, max_steps, jsonl_path,
                        progress=self.progress, recorder=self.recorder)

    def report(self) -> None:
        return None

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> LocalEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FleetEvaluator:
    """A :class:`lfp_baxter.lfp.runtime.fleet.Fleet` (child processes, or Ray actors) with :class:`LocalEvaluator`'s
    interface; closes the fleet with itself."""

    def __init__(self, fleet, progress: bool = True) -> None:
        self.fleet, self.progress = fleet, progress

    def evaluate(self, make_policy, task, starts, max_steps: int, jsonl_path: Path):
        return self.fleet.evaluate(make_policy, task, starts, max_steps, jsonl_path, progress=self.progress)

    def report(self) -> list[dict]:
        """The fleet's report; a Ray actor's entry also names the Ray node it ran on."""
        nodes = {r.name: r.node_id for r in self.fleet.robots if getattr(r, "node_id", None) is not None}
        return [{**entry, **({"node": nodes[entry["name"]]} if entry["name"] in nodes else {})}
                for entry in self.fleet.report()]

    def close(self) -> None:
        self.fleet.close()

    def __enter__(self) -> FleetEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
