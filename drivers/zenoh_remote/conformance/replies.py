"""The reply limit: trajectory_reply and pick_place_reply within 100 ms of the request
(docs/zenoh_protocol.md §5), over every such query the kit sent (it times each, ``Kit.ask``).

The kit times a round trip from its own host, which a busy client host can delay: the median of
each kind must be within the limit (a bridge that is slow to answer fails), and every query must
have been answered at all (within the client's 1 s timeout); the slowest is reported."""

from __future__ import annotations

import numpy as np

from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import TRAJECTORY_TIMEOUT_S


def reply_time(kit: Kit) -> Outcome:
    s = kit.settings
    if not kit.answered:  # run alone: a harmless command of its own (a hold of the measured position)
        kit.link.heartbeats.on()
        request_id = protocol.new_request_id()
        trajectory = kit.hold(kit.arm_position())
        kit.ask(kit.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
        kit.link.wait_until(lambda: kit.first_result(request_id), trajectory.duration + 2.0)
    answered = list(kit.answered)
    took = [TRAJECTORY_TIMEOUT_S if a.took_s is None else a.took_s for a in answered]
    worst = max(range(len(answered)), key=lambda i: took[i])
    kinds = {kit.keys.trajectory: "trajectory", kit.keys.pick_place: "pick_place"}
    medians = {kinds[key]: float(np.median([t for a, t in zip(answered, took) if a.key == key]))
               for key in kinds if any(a.key == key for a in answered)}
    slowest = answered[worst]
    what = (f"{len(answered)} trajectory / pick_place queries, median "
            + ", ".join(f"{kind} {m * 1000:.0f} ms" for kind, m in medians.items())
            + f"; the slowest answered in {took[worst] * 1000:.0f} ms ({kinds[slowest.key]}, "
              f"{slowest.check or 'reply_time'})")
    unanswered = [a for a in answered if a.took_s is None]
    if unanswered:
        raise Failed(f"{len(unanswered)} queries not answered within {TRAJECTORY_TIMEOUT_S:g} s "
                     f"({', '.join(sorted({a.check for a in unanswered}))}); {what}", TRAJECTORY_TIMEOUT_S)
    median = max(medians.values())
    if median > s.max_reply_s:
        raise Failed(f"replies later than {s.max_reply_s * 1000:.0f} ms: {what}", median)
    return Outcome(median, what)
