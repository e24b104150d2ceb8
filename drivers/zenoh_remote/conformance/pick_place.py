"""pick_place: a tiny one runs to its end with exactly one result; one stopped in its carry says
so, naming segment 2, and the arm stays still.

The wrist roll turns ``pick_place_rad`` to the "grasp", the gripper closes, ``pick_place_rad``
further in the carry, the gripper opens, and the retract turns it back. A real gripper really
closes and opens: keep fingers and objects clear of it. The kit opens the gripper again after a
pick_place that stopped with it closed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import (
    GRIPPER_EVENT_S,
    GRIPPER_TIMEOUT_S,
    TRAJECTORY_TIMEOUT_S,
)
from lfp_baxter.drivers.zenoh_remote.conformance.stopping import stop_and_judge


def start_pick_place(kit: Kit, toward_start: bool) -> tuple[str, tuple[JointTrajectory, ...], float, float]:
    """Accepted, a tiny slow pick_place of the wrist roll. Returns its id, its segments, when the
    reply came, and the direction it turns."""
    s = kit.settings
    kit.link.heartbeats.on()
    q = kit.arm_position()
    j = kit.arm.index(kit.motion_joint)
    direction = kit.direction(q, j, toward_start)
    grasp, release = q.copy(), q.copy()
    grasp[j] += direction * s.pick_place_rad
    release[j] += 2 * direction * s.pick_place_rad
    t = s.pick_place_segment_s
    segments = (kit.trajectory(q, grasp, t), kit.trajectory(grasp, release, t), kit.trajectory(release, q, 2 * t))
    request_id = protocol.new_request_id()
    data = kit.ask(kit.keys.pick_place, protocol.encode_pick_place(request_id, segments), TRAJECTORY_TIMEOUT_S)
    what = (f"a valid pick_place ({s.pick_place_rad:g} + {s.pick_place_rad:g} rad of {kit.motion_joint} and back, "
            f"{4 * t:g} s)")
    kit.accepted(data, protocol.decode_pick_place_answer, what, TRAJECTORY_TIMEOUT_S, stop_if_unreadable=True)
    return request_id, segments, time.monotonic(), direction


def one_result(kit: Kit, request_id: str) -> protocol.PickPlaceResult:
    """The pick_place's one result: a second one for the same id is awaited duplicate_wait_s."""
    time.sleep(kit.settings.duplicate_wait_s)
    results = kit.link.results_for(request_id)
    if len(results) != 1:
        raise Failed(f"{len(results)} pick_place_results for one pick_place (exactly one is published): "
                     + "; ".join(f"{r.outcome} in segment {r.segment}" for _, r in results))
    return results[0].message


def open_gripper(kit: Kit) -> str | None:
    """Open the gripper again (after a pick_place stopped with it closed); what went wrong, or None."""
    try:
        data = kit.ask(kit.keys.gripper, protocol.encode_gripper(protocol.GripperCommand(1.0)), GRIPPER_TIMEOUT_S)
        if data is None:
            return f"no reply within {GRIPPER_TIMEOUT_S:g} s to the kit's gripper open"
        reply = protocol.decode_reply(data)
    except (protocol.ProtocolError, Failed) as error:
        return f"the kit's gripper open: {getattr(error, 'detail', error)}"
    return None if reply.ok else f"the kit's gripper open was refused: {reply.error}"


@dataclass(frozen=True)
class ExecutedPickPlace:
    """The pick_place of ``pick_place_succeeds`` (shared with the checks of what the robot did
    in it): its segments, when its reply came (monotonic), its one result, succeeded, and the
    joint states from before it was sent to one stamped after its result."""

    segments: tuple[JointTrajectory, ...]
    accepted: float
    result: protocol.PickPlaceResult
    states: list[Arrived]


def executed_pick_place(kit: Kit) -> ExecutedPickPlace:
    """The pick_place run to its end; made by the first check that needs it."""
    if isinstance(kit.pick_placed, Failed):
        raise Failed(kit.pick_placed.detail)
    if kit.pick_placed is None:
        try:
            kit.pick_placed = _execute(kit)
        except Failed as failure:
            kit.pick_placed = failure
            raise
    return kit.pick_placed


def _execute(kit: Kit) -> ExecutedPickPlace:
    link = kit.link
    since = time.monotonic()
    request_id, segments, accepted, _ = start_pick_place(kit, toward_start=False)
    planned = sum(segment.duration for segment in segments)
    wait_s = planned + 2 * GRIPPER_EVENT_S + 2.0
    if link.wait_until(lambda: link.results_for(request_id), wait_s) is None:
        kit.stop_quietly("conformance: no pick_place_result")
        problem = open_gripper(kit)
        raise Failed(f"no pick_place_result within {wait_s:.1f} s ({planned:.1f} s of motion and two gripper "
                     f"events of at most {GRIPPER_EVENT_S:g} s); the kit sent stop"
                     + (f"; {problem}" if problem else ""))
    result = one_result(kit, request_id)
    if result.outcome != "succeeded":
        problem = open_gripper(kit)
        raise Failed(f"outcome {result.outcome!r} in segment {result.segment}: {result.error}"
                     + (f"; {problem}" if problem else ""))

    def stamped_after_result() -> bool:
        latest = link.latest_state()
        return latest is not None and latest.message.stamp >= result.stamp

    link.wait_until(stamped_after_result, 1.0)  # the bridge publishes one right after the result (§7)
    return ExecutedPickPlace(segments, accepted, result, link.states_since(since))


def pick_place_succeeds(kit: Kit) -> Outcome:
    s = kit.settings
    p = executed_pick_place(kit)
    segments, result = p.segments, p.result
    planned = sum(segment.duration for segment in segments)
    _, state = kit.fresh_state()
    measured = state.select(kit.arm)
    end = float(np.abs(measured - segments[-1].positions[-1]).max())
    reported = float(np.abs(np.asarray(result.final_position, float) - measured).max())
    ran = result.duration
    detail = (f"one pick_place_result, succeeded, segment {result.segment}, closed_on_object "
              f"{result.closed_on_object}; {ran:.2f} s on the bridge's clock ({planned:.2f} s of motion and the "
              f"two gripper events), ended {end:.4f} rad from the last point")
    if result.segment != 3 or result.closed_on_object is None:
        raise Failed(f"a succeeded result must name segment 3 and say whether the gripper closed on something: "
                     f"{detail}", end)
    if ran < planned - 0.05:
        raise Failed(f"executed in {ran:.2f} s on the bridge's clock, less than the {planned:.2f} s of motion "
                     "(were segments skipped?)", end)
    if reported > s.still_tolerance_rad:
        raise Failed(f"result's final_position is {reported:.4f} rad from the measured position", end)
    if end > s.tracking_tolerance_rad:
        raise Failed(detail, end)
    return Outcome(end, detail)


def pick_place_stop(kit: Kit) -> Outcome:
    s, link = kit.settings, kit.link
    request_id, segments, accepted, direction = start_pick_place(kit, toward_start=True)
    j = kit.arm.index(kit.motion_joint)
    # Stop in the carry, once the wrist roll is 40 % of the way through it: after the close,
    # however long a real gripper takes.
    mark = segments[1].positions[0, j] + direction * 0.4 * s.pick_place_rad

    def in_the_carry() -> bool:
        latest = link.latest_state()
        if latest is None:
            return False
        state = latest.message
        return (state.position[state.names.index(kit.motion_joint)] - mark) * direction >= 0

    wait_s = segments[0].duration + GRIPPER_EVENT_S + segments[1].duration
    try:
        if not link.wait_until(in_the_carry, wait_s):
            kit.stop_quietly("conformance: the carry did not start")
            results = link.results_for(request_id)
            raise Failed(f"the carry was not 40 % done within {wait_s:.1f} s (segment 1, the gripper's close, "
                         "the carry); the kit sent stop"
                         + (f"; result: {results[0].message.outcome}: {results[0].message.error}" if results else ""))
        outcome = stop_and_judge(kit, request_id, segments[1], accepted)
        result = one_result(kit, request_id)
        if result.segment != 2 or "segment 2" not in (result.error or ""):
            raise Failed(f"stopped in the carry, but the result names segment {result.segment}: {result.error}",
                         outcome.measured)
        if result.closed_on_object is None:
            raise Failed("stopped in the carry, after the close, but closed_on_object is null", outcome.measured)
    finally:
        problem = open_gripper(kit)
    if problem:
        raise Failed(problem, outcome.measured)
    outcome.detail = f"segment {result.segment} named; {outcome.detail}; the kit opened the gripper"
    return outcome
