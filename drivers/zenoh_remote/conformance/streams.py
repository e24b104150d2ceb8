"""Presence and streams: the liveliness token, joint states, status, the camera's latest frame."""

from __future__ import annotations

import time

import numpy as np

from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import CAMERA_TIMEOUT_S


def bridge_alive(kit: Kit) -> Outcome:
    link, a = kit.link, kit.address
    since = kit.wait_alive()
    if since is None:
        if link.latest_state() is None and link.latest_status() is None:  # not a hung bridge: none at all
            kit.absent = (f"no bridge for robot {a.robot_id!r} at {a.host}:{a.port} "
                          "(no token, no joint state, no status)")
        raise Failed(f"no liveliness token on {kit.keys.alive} within {kit.settings.connect_timeout_s:g} s "
                     f"(is a bridge for robot {a.robot_id!r} listening at {a.host}:{a.port}?)")
    return Outcome(max(0.0, since - link.opened), f"token {kit.keys.alive}")


def joint_state_rate(kit: Kit) -> Outcome:
    s, link = kit.settings, kit.link
    # The connect timeout counts from the session's opening (bridge_alive has waited already).
    wait_s = max(0.5, link.opened + s.connect_timeout_s - time.monotonic())
    if link.wait_until(link.latest_state, wait_s) is None:
        raise Failed(f"no joint state on {kit.keys.joint_states} within {s.connect_timeout_s:g} s "
                     "of connecting", 0.0)
    start = time.monotonic()
    time.sleep(s.state_window_s)
    end = time.monotonic()
    kit.window = (start, end)
    states = link.states_since(start, end)
    arrivals = np.array([t for t, _ in states])
    span = arrivals[-1] - arrivals[0] if len(states) > 1 else 0.0
    rate = (len(states) - 1) / span if span > 0 else 0.0  # states per second between the first and the last
    stamps = np.array([st.stamp for _, st in states])
    steps = np.diff(stamps) if len(stamps) > 1 else np.array([])
    new = int(np.sum(steps > 0))
    lowest = s.min_state_rate_hz * (1 - s.rate_slack)
    problems = []
    if rate < lowest:
        problems.append(f"{len(states)} states in {end - start:.2f} s ({rate:.1f} Hz)")
    if len(stamps) > 1 and stamps[-1] > stamps[0]:  # the clock advanced: every state must be a new one
        if new / span < lowest:
            problems.append(f"{new + 1} distinct stamps in {len(states)} states ({new / span:.1f} Hz of new states): "
                            "states re-published")
        rate = min(rate, new / span)
        stamped = f"{new + 1} distinct stamps"
    else:  # a simulation's clock stands still while nothing moves: joint_state_motion counts new states
        stamped = "the bridge's clock stood still (new states are counted while the arm moves)"
    missing = sorted({n for _, st in states for n in kit.arm if n not in st.names})
    if missing:
        problems.append(f"arm joints missing: {', '.join(missing)}")
    back = np.flatnonzero(steps < 0)
    if len(back):
        i = int(back[0])
        problems.append(f"stamp went back from {stamps[i]:.6f} to {stamps[i + 1]:.6f}")
    if link.malformed("joint_states"):
        problems.append(f"malformed joint_state: {link.malformed('joint_states')}")
    if states:
        kit.start_position = states[-1].message.select(kit.arm) if not missing else None
    gaps = np.diff(arrivals)
    largest = f"largest gap {gaps.max() * 1000:.0f} ms" if len(gaps) else "no gaps measured"
    detail = f"{len(states)} states in {end - start:.2f} s, {largest}, {stamped}, stamps non-decreasing, all arm joints"
    if problems:
        raise Failed("; ".join(problems), rate)
    return Outcome(rate, detail)


def status_stream(kit: Kit) -> Outcome:
    s, link = kit.settings, kit.link
    if kit.window is None:  # run alone: observe a window of its own
        start = time.monotonic()
        time.sleep(s.state_window_s)
        kit.window = (start, time.monotonic())
    start, end = kit.window
    arrivals = [a.at for a in link.statuses_since(start, end)]
    latest = link.latest_status()
    if latest is None:
        raise Failed(f"no status on {kit.keys.status} within {end - start:.1f} s")
    edges = [start, *arrivals, end]
    gap = float(np.max(np.diff(edges)))
    if link.malformed("status"):
        raise Failed(f"malformed status: {link.malformed('status')}", gap)
    if gap > s.max_status_gap_s:
        raise Failed(f"{len(arrivals)} statuses in {end - start:.2f} s", gap)
    if latest.message.state == "fault":
        raise Failed(f"the bridge reports fault: {latest.message.detail}", gap)
    return Outcome(gap, f"{len(arrivals)} statuses in {end - start:.2f} s, state {latest.message.state}")


def camera_frame(kit: Kit) -> Outcome:
    link = kit.link
    if link.wait_until(link.latest_state, 0.5) is None:
        raise Failed("no joint state yet, so the bridge's clock (and the frame's age) is unknown")
    sent = time.monotonic()
    data = kit.ask(kit.keys.camera, protocol.encode_frame_request(), CAMERA_TIMEOUT_S)
    took = time.monotonic() - sent
    if data is None:
        raise Failed(f"no reply within {CAMERA_TIMEOUT_S:g} s")
    now = link.bridge_now()
    try:
        answer = protocol.decode_frame_answer(data)
    except protocol.ProtocolError as error:
        raise Failed(f"malformed reply: {error}") from None
    if isinstance(answer, protocol.Reply):
        raise Failed(f"no frame: {answer.error}")
    age = now - answer.stamp
    height, width = answer.image.shape[:2]
    detail = f"{width} x {height} rgb8, reply in {took * 1000:.0f} ms"
    if kit.frame_size is not None and (height, width) != tuple(kit.frame_size):
        raise Failed(f"frame is {width} x {height}, the workspace's camera is "
                     f"{kit.frame_size[1]} x {kit.frame_size[0]}", age)
    if age < -0.1:  # stamped ahead of the joint states: two different clocks
        raise Failed(f"frame stamped {-age:.3f} s ahead of the joint states' clock: every stamp must be "
                     "the bridge's clock", age)
    if age > kit.settings.max_frame_age_s:
        raise Failed(f"frame is {age:.3f} s old; {detail}", age)
    return Outcome(age, detail)
