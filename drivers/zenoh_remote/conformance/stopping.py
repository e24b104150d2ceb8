"""Stop and watchdog: no heartbeat, no command; heartbeats that stop, or a stop query, mid-motion
stop the arm, and it stays still, within max_stop_s.

The motion turns the wrist roll (``right_w2``) by ``motion_rad`` over ``motion_s`` and is
stopped part way.
"""

from __future__ import annotations

import time

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.refusals import expect_refusal
from lfp_baxter.drivers.zenoh_remote.conformance.settings import STOP_TIMEOUT_S, TRAJECTORY_TIMEOUT_S


def refuse_without_heartbeat(kit: Kit) -> Outcome:
    s, link = kit.settings, kit.link
    q = kit.arm_position()
    link.heartbeats.off()
    try:
        time.sleep(s.watchdog_s + 0.2)
        request_id = protocol.new_request_id()
        outcome = expect_refusal(kit, protocol.encode_trajectory(request_id, kit.hold(q)), request_id,
                                 f"a trajectory {s.watchdog_s + 0.2:g} s after the last heartbeat", heartbeats=False)
    finally:
        link.heartbeats.on()
        time.sleep(2 * s.heartbeat_period_s)  # fresh heartbeats before the next check
    return outcome


def start_motion(kit: Kit, toward_start: bool) -> tuple[str, JointTrajectory, float]:
    """Accepted, a slow small move of the wrist roll; returns its id, the trajectory and when
    the reply came."""
    s = kit.settings
    kit.link.heartbeats.on()
    q = kit.arm_position()
    j = kit.arm.index(kit.motion_joint)
    target = q.copy()
    target[j] += kit.direction(q, j, toward_start) * s.motion_rad
    trajectory = kit.trajectory(q, target, s.motion_s)
    request_id = protocol.new_request_id()
    data = kit.ask(kit.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
    kit.accepted(data, protocol.decode_trajectory_answer,
                 f"a valid trajectory ({s.motion_rad:g} rad of {kit.motion_joint} in {s.motion_s:g} s)", TRAJECTORY_TIMEOUT_S)
    return request_id, trajectory, time.monotonic()


def judge_stop(kit: Kit, request_id: str, trajectory: JointTrajectory, accepted: float, reference: float,
               what: str) -> Outcome:
    """After ``reference`` (the watchdog's deadline, or when stop was sent): the first result for
    ``request_id`` must say stopped, and the arm be still, within max_stop_s."""
    s, link = kit.settings, kit.link
    limit_at = reference + s.max_stop_s
    got = link.wait_until(lambda: kit.first_result(request_id), limit_at + 1.0 - time.monotonic())
    if got is None:
        kit.stop_quietly("conformance: the bridge did not stop")
        raise Failed(f"no result within {s.max_stop_s + 1.0:g} s of {what}: the arm was not "
                     "stopped (the kit sent stop)")
    arrived, result = got
    if result.outcome != "stopped":
        raise Failed(f"outcome {result.outcome!r}, not 'stopped', after {what}"
                     + (" (did the trajectory run in real time?)" if result.outcome == "succeeded" else "")
                     + (f": {result.error}" if result.error else ""), arrived - reference)
    time.sleep(0.4)  # watch the arm stay still
    states = link.states_since(accepted)
    j = kit.arm.index(kit.motion_joint)
    positions = np.array([st.select(kit.arm) for _, st in states])
    velocities = np.array([np.abs(st.velocity[[st.names.index(n) for n in kit.arm]]).max() for _, st in states])
    times = np.array([t for t, _ in states])
    if len(states) < 3:
        raise Failed(f"only {len(states)} joint states while the arm moved and stopped")
    moved_before = float(np.abs(positions[times <= reference, j] - positions[0, j]).max(initial=0.0))
    if moved_before <= s.still_tolerance_rad:
        raise Failed(f"the arm had not moved ({moved_before:.4f} rad) before {what}: nothing to stop")
    still = (np.abs(positions - positions[-1]).max(axis=1) <= s.still_tolerance_rad) & \
            (velocities <= s.still_velocity_rad_s)
    moving = np.flatnonzero(~still)
    if len(moving) and moving[-1] == len(states) - 1:
        raise Failed(f"the arm still reports {velocities[-1]:.3f} rad/s", None)
    still_from = times[moving[-1] + 1] if len(moving) else times[0]
    measured = max(arrived, still_from) - reference
    if result.final_position is None:  # allowed by the protocol, but a robot standing still is measurable
        raise Failed(f"result's final_position is null: the bridge could not measure where the arm stopped "
                     f"({result.error})", None)
    final = np.asarray(result.final_position, dtype=float)
    left = float(np.abs(trajectory.positions[-1, j] - positions[-1, j]))
    detail = (f"result 'stopped' {(arrived - reference) * 1000:+.0f} ms, arm still (within "
              f"{s.still_tolerance_rad:g} rad, <= {s.still_velocity_rad_s:g} rad/s) from "
              f"{(still_from - reference) * 1000:+.0f} ms after {what}; moved {moved_before:.4f} rad before, "
              f"stopped {left:.4f} rad short of the end ({result.error})")
    if np.abs(final - positions[-1]).max() > s.still_tolerance_rad:
        raise Failed(f"result's final_position is {np.abs(final - positions[-1]).max():.4f} rad from the "
                     "measured position", measured)
    if measured > s.max_stop_s:
        raise Failed(detail, measured)
    return Outcome(measured, detail)


def stop_and_judge(kit: Kit, request_id: str, trajectory: JointTrajectory, accepted: float) -> Outcome:
    """Send stop now: it must be answered ok, and the command stopped (``judge_stop``)."""
    sent = time.monotonic()
    data = kit.ask(kit.keys.stop, protocol.encode_stop("conformance check"), STOP_TIMEOUT_S)
    took = time.monotonic() - sent
    if data is None:
        outcome = judge_stop(kit, request_id, trajectory, accepted, sent, "the stop query")
        raise Failed(f"no reply to stop within {STOP_TIMEOUT_S:g} s ({outcome.detail})", outcome.measured)
    try:
        reply = protocol.decode_reply(data)
    except protocol.ProtocolError as error:
        raise Failed(f"malformed reply to stop: {error}") from None
    outcome = judge_stop(kit, request_id, trajectory, accepted, sent, "the stop query")
    if not reply.ok:
        raise Failed(f"stop answered ok=false: {reply.error}", outcome.measured)
    outcome.detail = f"reply in {took * 1000:.0f} ms; {outcome.detail}"
    return outcome


def watchdog_stop(kit: Kit) -> Outcome:
    s, link = kit.settings, kit.link
    request_id, trajectory, accepted = start_motion(kit, toward_start=False)
    try:
        time.sleep(s.run_before_stop_s)
        last = link.heartbeats.off()
        outcome = judge_stop(kit, request_id, trajectory, accepted, last + s.watchdog_s,
                             f"the last heartbeat + the {s.watchdog_s:g} s watchdog")
    finally:
        link.heartbeats.on()
        time.sleep(2 * s.heartbeat_period_s)
    # The watchdog's own delay: the result 'stopped' after the last heartbeat (judge_stop waited for it).
    fired = kit.first_result(request_id).at - last
    detail = f"result 'stopped' {fired * 1000:.0f} ms after the last heartbeat; {outcome.detail}"
    if fired > s.max_watchdog_s:
        raise Failed(f"the watchdog fired {fired:.3f} s after the last heartbeat, later than the protocol's "
                     f"{s.watchdog_s:g} s allows (limit {s.max_watchdog_s:g} s): {detail}", fired)
    return Outcome(fired, detail)


def stop_command(kit: Kit) -> Outcome:
    request_id, trajectory, accepted = start_motion(kit, toward_start=True)
    time.sleep(kit.settings.run_before_stop_s)
    return stop_and_judge(kit, request_id, trajectory, accepted)
