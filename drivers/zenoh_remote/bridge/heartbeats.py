"""The client's heartbeats as the bridge's watchdog sees them (§7)."""

from __future__ import annotations

import logging
import time

import zenoh

from lfp_baxter.drivers.zenoh_remote.wire import framing, messages
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError

__all__ = ["HeartbeatWatch"]

log = logging.getLogger(__name__)


class HeartbeatWatch:
    """When the last valid heartbeat arrived, on the bridge's monotonic clock. ``Bridge`` takes
    one (``heartbeat_watch``): a bridge that feeds its watchdog otherwise overrides ``on_sample``."""

    def __init__(self) -> None:
        self._last_arrival: float | None = None
        self._last: messages.Heartbeat | None = None
        self._warned_versions: set[int] = set()

    @property
    def last(self) -> messages.Heartbeat | None:
        """The last valid heartbeat (which client sent it), or None before the first."""
        return self._last

    def age(self) -> float | None:
        """Seconds since the last valid heartbeat; None before the first."""
        last = self._last_arrival
        return None if last is None else time.monotonic() - last

    def on_sample(self, sample: zenoh.Sample) -> None:
        """A valid heartbeat feeds the watchdog; a malformed one is dropped and logged (§6)."""
        arrived = time.monotonic()
        try:
            data = sample.payload.to_bytes()
            heartbeat = messages.decode_heartbeat(data)
        except ProtocolError as error:
            version = framing.peek_version(data)
            if version in framing.SUPERSEDED and version not in self._warned_versions:
                self._warned_versions.add(version)  # an old client: say so once, loudly
                log.warning("dropping heartbeats of protocol version %s: %s", version, error)
            else:
                log.debug("dropped a malformed heartbeat: %s", error)
            return
        except Exception:
            log.exception("heartbeat")
            return
        previous, self._last = self._last, heartbeat
        self._last_arrival = arrived
        if previous is None or previous.client_id != heartbeat.client_id:
            log.info("heartbeats from client %s", heartbeat.client_id)
