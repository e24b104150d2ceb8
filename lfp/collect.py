"""Record the experiment's episodes through a driver: human demonstrations and robot primitives.

Works with any backend of the driver interface. Each episode is written whole (atomically) by the
episode store, so an interrupted collect leaves only complete episodes, and a rerun resumes by
skipping them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterable

from tqdm import tqdm

from drivers.base import RobotDriver
from lfp.episodes import EpisodeStore
from lfp.tasks import DEMONSTRATION, EpisodeSpec, all_episodes


class CollectError(RuntimeError):
    """An episode could not be recorded as specified (the puck went somewhere else)."""


@dataclass
class CollectReport:
    recorded: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    discarded_partials: int = 0
    seconds: float = 0.0


def record_episode(driver: RobotDriver, spec: EpisodeSpec, recorder=None):
    """Run one episode on ``driver``: (frames, timestamps). Demonstrations use the human.

    ``recorder`` (a :class:`lfp.recording.LoopRecorder` attached to ``driver``) logs each frame's
    step: the driver logs the frame and the arm, this the action and the cell."""
    if recorder is not None:
        recorder.begin_trajectory(f"{spec.kind} {spec.name} from {spec.start}")
    if spec.kind == DEMONSTRATION:
        human = driver.human_demonstrator()
        human.start(spec.start)
        observe, move, finish = human.observe, human.move, human.finish
    else:
        driver.reset_puck(spec.start)
        observe, move, finish = driver.observe, driver.perform, None
    try:
        if recorder is not None:
            recorder.next_step()
        observation = observe()
        frames, stamps = [observation.image], [observation.stamp]
        if recorder is not None:
            recorder.log_episode_step(spec.name, 0, None, spec.start)
        for action, expected in zip(spec.actions, spec.cells[1:]):
            if recorder is not None:
                recorder.next_step()
            outcome = move(action)
            if outcome.cell != expected:
                raise CollectError(
                    f"{spec.name}: {action.value} from {outcome.start} ended in {outcome.cell}, "
                    f"expected {expected}")
            observation = observe()
            frames.append(observation.image)
            stamps.append(observation.stamp)
            if recorder is not None:
                recorder.log_episode_step(spec.name, len(frames) - 1, action, outcome.cell)
    finally:
        if finish is not None:
            finish()
    return frames, stamps


def collect(driver: RobotDriver, store: EpisodeStore, episodes: Iterable[EpisodeSpec] | None = None,
            progress: bool = True, recorder=None) -> CollectReport:
    """Record every episode in ``episodes`` (default: all of the protocol's) not yet in ``store``
    (and, with ``recorder``, into a Rerun recording as they are recorded)."""
    started = time.perf_counter()
    report = CollectReport(discarded_partials=store.discard_partials())
    specs = list(all_episodes() if episodes is None else episodes)
    done = {s.name for s in specs if store.complete(s.name)}  # each manifest read once
    todo = [s for s in specs if s.name not in done]
    report.skipped = [s.name for s in specs if s.name in done]
    description = driver.describe()
    bar = tqdm(total=sum(len(s.cells) for s in todo), unit="frame", desc="collect", disable=not progress)
    try:
        for spec in todo:
            bar.set_postfix_str(spec.name)
            frames, stamps = record_episode(driver, spec, recorder)
            store.write(spec, frames, stamps, camera=description.get("camera", {}), source=description)
            report.recorded.append(spec.name)
            bar.update(len(frames))
    finally:
        bar.close()
    report.seconds = time.perf_counter() - started
    return report
