"""The reply limit: every trajectory_reply and pick_place_reply within 100 ms of the request
(docs/zenoh_protocol.md §5), over every such query the kit sent (it times each, ``Kit.ask``)."""

from __future__ import annotations

from drivers.zenoh_remote import protocol
from drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from drivers.zenoh_remote.conformance.settings import TRAJECTORY_TIMEOUT_S


def reply_time(kit: Kit) -> Outcome:
    s = kit.settings
    if not kit.answered:  # run alone: a harmless command of its own (a hold of the measured position)
        kit.link.heartbeats_on()
        request_id = protocol.new_request_id()
        trajectory = kit.hold(kit.arm_position())
        kit.ask(kit.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
        kit.link.wait_until(lambda: kit.first_result(request_id), trajectory.duration + 2.0)
    answered = list(kit.answered)
    took = [TRAJECTORY_TIMEOUT_S if a.took_s is None else a.took_s for a in answered]
    worst = max(range(len(answered)), key=lambda i: took[i])
    late = [a for a, t in zip(answered, took) if t > s.max_reply_s]
    kinds = {kit.keys.trajectory: "trajectory", kit.keys.pick_place: "pick_place"}
    slowest = answered[worst]
    what = (f"{len(answered)} trajectory / pick_place queries; the slowest answered in "
            f"{took[worst] * 1000:.0f} ms ({kinds[slowest.key]}, {slowest.check or 'reply_time'})")
    if slowest.took_s is None:
        what = f"{what}: no reply within {TRAJECTORY_TIMEOUT_S:g} s"
    if late:
        raise Failed(f"{len(late)} of {what}", took[worst])
    return Outcome(took[worst], what)
