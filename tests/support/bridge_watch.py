"""Watching a bridge from a second link, and the motions the fault tests command: what
tests/integration/test_transient_faults*.py share.

``Everything`` keeps every status and result that arrives on a ``BridgeLink`` (its one
extension point, a ``LinkListener``); ``CarryWatch`` says when a pick_place's carry begins (the
arm moved, came to rest at the grasp and moves again, within one execution); ``smooth_move`` and
``pick_place_from`` are motions any bridge accepts near the arm's rest pose.
"""

from __future__ import annotations

import json
import threading

import numpy as np
import zenoh

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.hardware import PickPlaceMotion
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink, LinkListener
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.wire.keys import zenoh_config

ARM_NAMES = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
BACK_WITHIN_S = 2.0  # a fault whose cause is gone is gone this soon (what the fault tests assert)


def figure(name: str, value) -> None:
    """A measured figure, printed (run with -s)."""
    print(f"\nFIGURE {name}: {value}")


class Everything(LinkListener):
    """Every status and result that arrives, with when."""

    def __init__(self) -> None:
        self.statuses: list[tuple[float, messages.Status]] = []
        self.results: list[tuple[float, object]] = []
        self.malformed: list[str] = []

    def on_status(self, arrived) -> None:
        self.statuses.append((arrived.at, arrived.message))

    def on_result(self, arrived) -> None:
        self.results.append((arrived.at, arrived.message))

    def on_malformed(self, stream: str, error: str) -> None:
        self.malformed.append(f"{stream}: {error}")

    def results_since(self, since: float) -> list:
        return [result for at, result in list(self.results) if at >= since]

    def statuses_since(self, since: float) -> list[tuple[float, messages.Status]]:
        return [(at, status) for at, status in list(self.statuses) if at >= since]


def watch(port: int, robot_id: str) -> tuple[BridgeLink, Everything]:
    everything = Everything()
    config = zenoh.Config.from_json5(json.dumps(zenoh_config("client", port)))
    return BridgeLink(config, robot_id, listeners=(everything,)), everything


def smooth_move(q0, q1, duration: float, dt: float = 0.01) -> JointTrajectory:
    """A rest-to-rest cosine move from q0 to q1 lasting ``duration``, exactly at rest at its end."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    phase, d = np.pi * t / duration, q1 - q0
    velocities = np.outer(np.sin(phase) * np.pi / (2 * duration), d)
    velocities[-1] = 0.0
    return JointTrajectory(ARM_NAMES, t, q0 + np.outer((1 - np.cos(phase)) / 2, d), velocities,
                           np.outer(np.cos(phase) * (np.pi / duration) ** 2 / 2, d))


def pick_place_from(q, seconds: float = 1.5) -> PickPlaceMotion:
    """Three moves of ``seconds`` each from ``q`` and back (the gripper acts between them)."""
    a, b = q + [0.15, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0], q + [-0.15, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    return PickPlaceMotion.from_segments((smooth_move(q, a, seconds), smooth_move(a, b, seconds),
                                          smooth_move(b, q, seconds)))


def no_nan(result) -> bool:
    return result.final_position is None or bool(np.all(np.isfinite(result.final_position)))


def back_after(everything: Everything, since: float) -> tuple[float, messages.Status] | None:
    """The first status out of fault that arrived after ``since``."""
    return next(((at, s) for at, s in everything.statuses_since(since) if s.state != "fault"), None)


REST_AT_GRASP_S = 0.1  # the stand-in's gripper closes in about 0.15 s; a waypoint's slow-down is shorter


class CarryWatch(LinkListener):
    """Calls ``then`` (once, on its own thread) when a carry begins: within one execution, the arm
    moved, came to rest for ``REST_AT_GRASP_S`` or more (the grasp: the gripper closes) and moves again."""

    def __init__(self, then) -> None:
        self.then, self.fired, self._phase, self._rest_since = then, False, 0, None
        self._executing = False

    def on_status(self, arrived) -> None:
        executing = arrived.message.state == "executing"
        if executing != self._executing:
            self._executing, self._phase = executing, 0

    def on_joint_state(self, arrived) -> None:
        if self.fired or not self._executing:
            return
        state = arrived.message
        velocity = state.velocity[[state.names.index(name) for name in ARM_NAMES]]
        moving = float(np.abs(velocity).max()) > 0.05
        if self._phase == 0 and moving:
            self._phase = 1
        elif self._phase == 1 and not moving:
            self._phase, self._rest_since = 2, arrived.at
        elif self._phase == 2 and moving:
            if arrived.at - self._rest_since >= REST_AT_GRASP_S:  # the gripper's close, not a waypoint
                self.fired = True
                threading.Thread(target=self.then, daemon=True).start()
            else:
                self._phase = 1
