"""Reconnection: a new session after closing the old finds the token and the joint states again,
and a trajectory sent on it succeeds."""

from __future__ import annotations

import time

import numpy as np

from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import TRAJECTORY_TIMEOUT_S


def reconnection(kit: Kit) -> Outcome:
    s = kit.settings
    kit.close()
    try:
        kit.link = kit.new_link()
    except Exception as error:
        raise Failed(f"cannot open a new Zenoh session: {error}") from None
    link = kit.link
    if kit.wait_alive() is None:
        raise Failed(f"no liveliness token within {s.connect_timeout_s:g} s after reconnecting")
    first = link.wait_until(lambda: link.first_state_at, s.connect_timeout_s)
    if first is None:
        raise Failed(f"no joint state within {s.connect_timeout_s:g} s after reconnecting")
    resumed = first - link.opened
    link.heartbeats.on()
    time.sleep(2 * s.heartbeat_period_s)
    q = kit.arm_position()
    # The trivial trajectory: back to where the kit found the arm if the motion checks left it
    # elsewhere (a few hundredths of a radian, slowly), else hold still.
    home = kit.start_position if kit.start_position is not None else q
    distance = float(np.abs(home - q).max())
    if distance > 1e-3 and distance < 0.2:
        trajectory = kit.trajectory(q, home, max(1.0, 20 * distance))
        what = f"a {distance:.3f} rad move back to where the kit found the arm"
    else:
        trajectory, what = kit.hold(q), "a hold of the measured position"
    request_id = protocol.new_request_id()
    data = kit.ask(kit.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
    if data is None:
        raise Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to a trajectory after reconnecting", resumed)
    try:
        answer = protocol.decode_trajectory_answer(data)
    except protocol.ProtocolError as error:
        raise Failed(f"malformed reply after reconnecting: {error}", resumed) from None
    if not answer.ok:
        raise Failed(f"{what} was refused after reconnecting: {answer.error}", resumed)
    got = link.wait_until(lambda: kit.first_result(request_id), trajectory.duration + 3.0)
    if got is None:
        kit.stop_quietly("conformance: no result")
        raise Failed(f"no trajectory_result within {trajectory.duration + 3.0:.1f} s after reconnecting", resumed)
    result = got.message
    if result.outcome != "succeeded":
        raise Failed(f"{what}: outcome {result.outcome!r}: {result.error}", resumed)
    if resumed > s.connect_timeout_s:
        raise Failed(f"joint states resumed {resumed:.2f} s after the new session opened", resumed)
    return Outcome(resumed, f"states resumed {resumed * 1000:.0f} ms after the new session opened; {what} succeeded")
