"""One motion run to its end and watched: the joint states, the frames and the result, for the
checks of what the robot does (``tracking``, ``camera_latency``).

The kit turns the wrist roll ``watch_rad`` in ``watch_s`` (rest to rest, toward where it found the
arm), asking for frames all along: ``frames_before_s`` with the arm at rest before, while it
moves, and ``frames_after_s`` after the result. The first check of them to run makes it.

The execution's start on the robot's clock is not in a ``trajectory_result``: it is the bridge's
clock when the reply came ("execution starts now", §5), estimated from the joint states either
side of the reply (a simulation's clock stands still until it moves, so never before the last
stamp seen before the reply).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit
from lfp_baxter.drivers.zenoh_remote.conformance.settings import CAMERA_TIMEOUT_S, TRAJECTORY_TIMEOUT_S
from lfp_baxter.drivers.zenoh_remote.wire import protocol

__all__ = ["TakenFrame", "WatchedMotion", "execution_start", "watched_motion"]

KEPT_WIDTH = 640  # frames are kept at most about this wide (a few seconds of HD frames would be GBs)


@dataclass(frozen=True)
class TakenFrame:
    """A frame as it arrived: when (``time.monotonic()``), its stamp, its age then on the
    bridge's clock (None: no joint state yet), its image (every n-th pixel of a frame wider
    than ``KEPT_WIDTH``)."""

    at: float
    stamp: float
    age: float | None
    image: np.ndarray


@dataclass(frozen=True)
class WatchedMotion:
    """The motion: its trajectory, when the reply and the result came (monotonic), the execution's
    start on the robot's clock, the result, the states from before it to the end of the watch, the
    frames (in arrival order) and why frames are missing, if they are."""

    trajectory: JointTrajectory
    accepted: float
    start_stamp: float
    result: protocol.TrajectoryExecutionResult
    result_at: float
    states: list[Arrived]
    frames: list[TakenFrame]
    frame_problem: str | None


def watched_motion(kit: Kit) -> WatchedMotion:
    """The motion the checks of what the robot does share; made by the first of them to run."""
    if isinstance(kit.watched, Failed):
        raise Failed(kit.watched.detail)
    if kit.watched is None:
        try:
            kit.watched = _watch(kit)
        except Failed as failure:
            kit.watched = failure
            raise
    return kit.watched


def execution_start(states: list[Arrived], accepted: float) -> float:
    """The bridge's clock at ``accepted`` (when the reply came), from the states either side of it."""
    before = [a for a in states if a.at <= accepted]
    after = [a for a in states if a.at > accepted]
    if not before and not after:
        raise Failed("no joint state around the trajectory's reply: its start on the robot's clock is unknown")
    estimates = [a.message.stamp - (a.at - accepted) for a in after[:3]]
    if before:
        estimates.append(before[-1].message.stamp)
    return max(estimates)


class _FrameTaker:
    """Asks for frames in a thread of its own, at most every ``period_s``, until stopped."""

    def __init__(self, kit: Kit, period_s: float) -> None:
        self.kit, self.period_s = kit, period_s
        self.frames: list[TakenFrame] = []
        self.problem: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="conformance-frames")

    def __enter__(self) -> _FrameTaker:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=CAMERA_TIMEOUT_S + 1.0)

    def _run(self) -> None:
        link, key = self.kit.link, self.kit.keys.camera
        while not self._stop.is_set():
            asked = time.monotonic()
            try:
                data = link.query(key, protocol.encode_frame_request(), CAMERA_TIMEOUT_S, require_alive=False)
                answer = protocol.decode_frame_answer(data)
            except Exception as error:  # no reply, malformed: the checks say so
                self.problem = self.problem or f"a frame request: {type(error).__name__}: {error}"
                answer = None
            now, bridge_now = time.monotonic(), link.bridge_now()
            if isinstance(answer, protocol.Reply):
                self.problem = self.problem or f"no frame: {answer.error}"
            elif answer is not None:
                stride = max(1, -(-answer.image.shape[1] // KEPT_WIDTH))  # changed pixels: every stride-th counted
                age = None if bridge_now is None else bridge_now - answer.stamp
                self.frames.append(TakenFrame(now, answer.stamp, age, answer.image[::stride, ::stride].copy()))
            self._stop.wait(max(0.0, self.period_s - (time.monotonic() - asked)))


def _watch(kit: Kit) -> WatchedMotion:
    s, link = kit.settings, kit.link
    link.heartbeats.on()
    q = kit.arm_position()
    j = kit.arm.index(kit.motion_joint)
    target = q.copy()
    target[j] += kit.direction(q, j, toward_start=True) * s.watch_rad
    trajectory = kit.trajectory(q, target, s.watch_s)
    what = f"a valid trajectory ({s.watch_rad:g} rad of {kit.motion_joint} in {s.watch_s:g} s)"
    request_id = protocol.new_request_id()
    with _FrameTaker(kit, s.frame_period_s) as taker:
        time.sleep(s.frames_before_s)
        before, _ = kit.fresh_state()
        data = kit.ask(kit.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
        accepted = time.monotonic()
        kit.accepted(data, protocol.decode_trajectory_answer, what, TRAJECTORY_TIMEOUT_S, stop_if_unreadable=True)
        wait_s = trajectory.duration + 3.0
        got = link.wait_until(lambda: kit.first_result(request_id), wait_s)
        if got is None:
            kit.stop_quietly("conformance: no trajectory_result")
            raise Failed(f"no trajectory_result within {wait_s:.1f} s of {what} (the kit sent stop)")
        time.sleep(s.frames_after_s)
    states = link.states_since(before)
    result_at, result = got
    if result.outcome != "succeeded":
        raise Failed(f"{what}: outcome {result.outcome!r}: {result.error}")
    return WatchedMotion(trajectory, accepted, execution_start(states, accepted), result, result_at, states,
                         taker.frames, taker.problem)
