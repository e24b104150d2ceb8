"""The commands a client gave up on (drivers/zenoh_remote/client/abandoned.py): found in the
bridge's status and in a busy refusal, stopped once, waited for until the status says so."""

import threading
import time

from lfp_baxter.drivers.zenoh_remote.client.abandoned import AbandonedCommands
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.wire import messages


class StatusOnly:
    """Test double of a BridgeLink: only its latest status (the one thing the class reads)."""

    def __init__(self, state: str, detail: str) -> None:
        self.set(state, detail)

    def set(self, state: str, detail: str) -> None:
        self.status = Arrived(time.monotonic(), messages.Status(state, detail, stamp=1.0))

    def latest_status(self):
        return self.status


def test_a_command_given_up_on_is_found_where_the_bridge_executes_it_and_nowhere_else():
    abandoned = AbandonedCommands()
    abandoned.add("late-1")
    assert abandoned.executing(StatusOnly("executing", "late-1")) == "late-1"
    assert abandoned.executing(StatusOnly("executing", "mine-2")) is None  # one this client still awaits
    assert abandoned.executing(StatusOnly("holding", "pick_place late-1 stopped")) is None
    assert abandoned.busy_with("reset_puck: busy: executing pick_place late-1") == "late-1"
    assert abandoned.busy_with("reset_puck: busy: executing pick_place other") is None
    assert abandoned.busy_with("bridge in fault: late-1") is None and abandoned.busy_with(None) is None


def test_stopping_one_sends_a_stop_and_waits_until_the_status_moves_on():
    abandoned, bridge, stops = AbandonedCommands(), StatusOnly("executing", "late-1"), []
    abandoned.add("late-1")

    def stop():
        stops.append(time.monotonic())
        threading.Timer(0.2, bridge.set, ("holding", "pick_place late-1 stopped")).start()

    started = time.monotonic()
    abandoned.stop_executing(bridge, stop)
    assert len(stops) == 1 and time.monotonic() - started >= 0.2 and bridge.status.message.state == "holding"
    abandoned.stop_executing(bridge, stop)  # nothing executes now: no second stop
    assert len(stops) == 1


def test_a_refusal_names_the_command_where_the_status_does_not_yet():
    abandoned, bridge, stops = AbandonedCommands(), StatusOnly("idle", ""), []
    abandoned.add("late-1")
    abandoned.stop_executing(bridge, lambda: stops.append(1), "reset_puck: busy: executing pick_place late-1")
    assert stops == [1]
    abandoned.stop_executing(bridge, lambda: stops.append(2))  # neither status nor refusal names one
    assert stops == [1]
