"""Commands this client gave up on: a trajectory or pick_place whose query got no reply in time.

A bridge that was only held up (its process stopped for a while, its host swapping) answers its
queries once it runs again, the late ones too: it may then start a command the client has
already given up on, and refuse the client's next commands as "busy" with it. The client keeps
the ids of the commands it gave up on; ``recover()`` stops one the bridge executes, and a
command refused as busy with one is sent again once it is stopped.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable

from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink

__all__ = ["AbandonedCommands"]

log = logging.getLogger(__name__)

STOPPED_WITHIN_S = 2.0  # a stop ends an execution within 0.5 s (§7); the margin is for a loaded host
KEPT = 16  # ids remembered: far more than a client gives up on between two recoveries


class AbandonedCommands:
    """The ids of the latest commands whose query got no reply."""

    def __init__(self) -> None:
        self._ids: deque[str] = deque(maxlen=KEPT)

    def add(self, request_id: str) -> None:
        self._ids.append(request_id)

    def executing(self, bridge: BridgeLink) -> str | None:
        """The id of a command given up on that the bridge's status says it executes, or None."""
        latest = bridge.latest_status()
        if latest is None or latest.message.state != "executing":
            return None
        return next((i for i in self._ids if i in latest.message.detail), None)

    def busy_with(self, refusal: str | None) -> str | None:
        """The id of the command given up on that a refusal says the bridge is busy with, or None."""
        if not refusal or "busy: executing" not in refusal:
            return None
        return next((i for i in self._ids if i in refusal), None)

    def stop_executing(self, bridge: BridgeLink, stop: Callable[[], None], refusal: str | None = None) -> None:
        """Stop the command given up on that the bridge executes, as its status or ``refusal``
        says (nothing if none), and wait (bounded) until its status no longer says so."""
        request_id = self.executing(bridge) or self.busy_with(refusal)
        if request_id is None:
            return
        log.warning("the bridge executes %s, which this client gave up on (its reply never came): stopping it",
                    request_id)
        stop()
        deadline = time.monotonic() + STOPPED_WITHIN_S
        while self.executing(bridge) == request_id and time.monotonic() < deadline:
            time.sleep(0.02)
