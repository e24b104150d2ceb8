"""While the arm moves: the bridge's clock against the wall clock, the joint states (new ones, at
the protocol's rate), and the camera (a frame after the motion is not the one before re-stamped).

The three checks watch one motion, the first of them to run makes it (``observed_motion``): the
motion checks' turn of the wrist roll, watched ``observe_motion_s`` and then stopped. A robot's
clock runs at the wall clock's pace; a simulation may run faster unless paced (``lfp bridge
--realtime-factor 1``). A simulation's clock may stand still while nothing moves, so new states
(a new stamp, and new positions) are counted while the arm moves. Positions read in an
encoder's steps (the SO-101's) repeat while the slow turn is less than a step between states:
such a state is new where the joint's next change is one step (a re-stamped state shows the
motion since in a larger jump); continuous positions must change in every state.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.resolution import below_resolution, position_resolution
from lfp_baxter.drivers.zenoh_remote.conformance.settings import CAMERA_TIMEOUT_S, STOP_TIMEOUT_S
from lfp_baxter.drivers.zenoh_remote.conformance.stopping import start_motion
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived

MOVING_AFTER_S = 0.1  # a real arm starts moving this soon after the reply: states counted from then


@dataclass(frozen=True)
class ObservedMotion:
    """One watched motion: the states from the newest one before the command was sent until stop
    was sent, when the reply and the result came, the frames before and after (or why not)."""

    states: list[Arrived]
    accepted: float
    stopped: float
    result_at: float | None  # when the command's result came (it may have ended before the stop)
    frames: tuple[protocol.Frame, protocol.Frame] | None
    frame_problem: str | None


def observed_motion(kit: Kit) -> ObservedMotion:
    """The motion the moving checks share; made by the first of them to run."""
    if isinstance(kit.observed, Failed):
        raise Failed(kit.observed.detail)
    if kit.observed is None:
        try:
            kit.observed = _observe(kit)
        except Failed as failure:
            kit.observed = failure
            raise
    return kit.observed


def _frame(kit: Kit) -> protocol.Frame | str:
    data = kit.ask(kit.keys.camera, protocol.encode_frame_request(), CAMERA_TIMEOUT_S)
    if data is None:
        return f"no reply within {CAMERA_TIMEOUT_S:g} s to a frame request"
    try:
        answer = protocol.decode_frame_answer(data)
    except protocol.ProtocolError as error:
        return f"malformed reply to a frame request: {error}"
    return f"no frame: {answer.error}" if isinstance(answer, protocol.Reply) else answer


def _observe(kit: Kit) -> ObservedMotion:
    s, link = kit.settings, kit.link
    first = _frame(kit)
    time.sleep(2 * s.heartbeat_period_s)  # fresh heartbeats after the frame (a render may have held this host up)
    before, _ = kit.fresh_state()
    request_id, _, accepted = start_motion(kit, toward_start=False)
    time.sleep(s.observe_motion_s)
    stopped = time.monotonic()
    kit.stop_quietly("conformance: motion observed")
    got = link.wait_until(lambda: kit.first_result(request_id), STOP_TIMEOUT_S + 1.0)
    time.sleep(2 * s.heartbeat_period_s)  # let the arm settle before the frame after
    second = _frame(kit)
    problem = next((f for f in (first, second) if isinstance(f, str)), None)
    return ObservedMotion(link.states_since(before, stopped), accepted, stopped, None if got is None else got.at,
                          None if problem else (first, second), problem)


def _arm(kit: Kit, states: list[Arrived]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arrival times, stamps and arm positions of ``states``."""
    try:
        positions = np.array([a.message.select(kit.arm) for a in states])
    except (KeyError, ValueError) as error:
        raise Failed(f"the joint states lack arm joints: {error}") from None
    return (np.array([a.at for a in states]), np.array([a.message.stamp for a in states]),
            positions.reshape(len(states), len(kit.arm)))


def clock_realtime(kit: Kit) -> Outcome:
    s = kit.settings
    m = observed_motion(kit)
    at, stamps, positions = _arm(kit, m.states)
    moved = np.flatnonzero(np.abs(np.diff(positions, axis=0)).max(axis=1, initial=0.0) > 0) + 1
    if len(moved) == 0:
        raise Failed(f"the arm did not move in {s.observe_motion_s:g} s of a valid trajectory "
                     f"({len(m.states)} joint states): the bridge's clock cannot be measured")
    # From the last state before the arm moved to the last one that moved: the bridge's clock
    # while it executed (a simulation's may stand still before and after).
    i0, i1 = moved[0] - 1, moved[-1]
    wall, bridge = at[i1] - at[i0], stamps[i1] - stamps[i0]
    if wall <= 0:
        raise Failed("two joint states arrived at once: the bridge's clock cannot be measured")
    ratio = bridge / wall
    detail = (f"{bridge:.3f} s on the bridge's clock in {wall:.3f} s of wall clock while the arm moved "
              f"({i1 - i0 + 1} joint states)")
    if abs(ratio - 1) > s.clock_tolerance:
        raise Failed(f"the bridge's clock runs {ratio:.3g} x the wall clock; a robot runs in real time "
                     f"(sim: --realtime-factor 1): {detail}", ratio)
    return Outcome(ratio, detail)


def joint_state_motion(kit: Kit) -> Outcome:
    s = kit.settings
    m = observed_motion(kit)
    end = m.stopped if m.result_at is None else min(m.stopped, m.result_at)
    at, stamps, positions = _arm(kit, m.states)
    window = np.flatnonzero((at >= m.accepted + MOVING_AFTER_S) & (at <= end))
    window = window[window > 0]  # each compared with the state before it
    if len(window) < 3:
        ended = "" if m.result_at is None else f"; the trajectory ended {m.result_at - m.accepted:.2f} s after its reply"
        raise Failed(f"only {len(window)} joint states while the arm was commanded to move{ended}", 0.0)
    span = at[window[-1]] - at[window[0] - 1]
    new_stamp = stamps[window] > stamps[window - 1]
    new_position = np.abs(positions[window] - positions[window - 1]).max(axis=1) > 0
    # Positions read in an encoder's steps stay put while the joint turns less than a step
    # between states: such a state is new if the next change is one step.
    turned = positions[:, kit.arm.index(kit.motion_joint)]
    step = position_resolution(turned[window[0] - 1:window[-1] + 1])
    excused = np.zeros(len(window), dtype=bool)
    if step is not None:
        unchanged = np.zeros(len(turned), dtype=bool)
        unchanged[window] = new_stamp & ~new_position
        excused = below_resolution(turned, unchanged, step)[window]
    distinct = int(np.sum(new_stamp & (new_position | excused)))
    rate = distinct / span
    detail = (f"{distinct} new states of {len(window)} in {span:.2f} s while {kit.motion_joint} turned "
              f"({int(np.sum(~new_stamp))} repeated a stamp, {int(np.sum(new_stamp & ~new_position & ~excused))} "
              f"a new stamp with the positions unchanged")
    detail += ")" if step is None else (f"; {int(np.sum(excused))} unchanged below the joint states' "
                                        f"resolution, {step * 1000:.2f} mrad steps, the next change one step)")
    if rate < s.min_state_rate_hz * (1 - s.rate_slack):
        raise Failed(detail, rate)
    return Outcome(rate, detail)


def camera_fresh(kit: Kit) -> Outcome:
    m = observed_motion(kit)
    if m.frame_problem is not None:
        raise Failed(m.frame_problem)
    _, _, positions = _arm(kit, m.states)
    if len(positions) < 2 or not np.abs(positions - positions[0]).max() > kit.settings.unmoved_tolerance_rad:
        raise Failed(f"the arm did not move in {kit.settings.observe_motion_s:g} s of a valid trajectory: the frames "
                     "before and after cannot be compared")
    a, b = m.frames
    later = b.stamp - a.stamp
    if later < 0:
        raise Failed(f"the frame after the motion is stamped {-later:.3f} s before the one before it", later)
    same = a.image.shape == b.image.shape and np.array_equal(a.image, b.image)
    if same and later > 0:
        raise Failed(f"the frame after the arm moved is the one before it, pixel for pixel, stamped {later:.3f} s "
                     "later: a stale frame re-stamped", later)
    if same:
        return Outcome(later, "the same frame with the same stamp: nothing in view moved (the latest frame the bridge "
                              "has)")
    changed = np.any(a.image != b.image, axis=2).mean() if a.image.shape == b.image.shape else 1.0
    return Outcome(later, f"a new frame {later:.3f} s later on the bridge's clock, {changed * 100:.2f} % of pixels "
                          "changed")
