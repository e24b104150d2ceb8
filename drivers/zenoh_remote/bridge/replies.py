"""Exactly one reply per query (docs/zenoh_protocol.md §6): the Zenoh callback of every
queryable, and the replies a refusal is made of."""

from __future__ import annotations

import logging
import re
from collections.abc import Callable

import zenoh

from lfp_baxter.drivers.zenoh_remote.wire import framing, messages
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.fields import ID_PATTERN

__all__ = ["answering", "failed", "quietly", "request_id_of"]

log = logging.getLogger(__name__)


def answering(key: str, answer: Callable[[str, bytes], bytes]) -> Callable[[zenoh.Query], None]:
    """Zenoh's callback for queryable ``key``: exactly one reply, ``answer(key, payload)``'s,
    whatever it does (an exception is a failed ``reply`` saying so), and never ``reply_err``.

    Each query is dropped as soon as it is answered: Zenoh finishes a query for the client only
    when the Query object goes away."""

    def on_query(query: zenoh.Query) -> None:
        try:
            payload = query.payload
            data = b"" if payload is None else payload.to_bytes()
            try:
                reply = answer(key, data)
            except Exception as error:  # a bug or an unexpected robot error: say so, keep serving
                log.exception("handler for %s", key)
                reply = failed(f"bridge error: {type(error).__name__}: {error}")
            # Reply on the queryable's own key: it is the query's key for a plain query
            # and, unlike a wildcard the client may have used, always a valid reply key.
            query.reply(key, reply)
        except Exception:
            log.exception("could not answer a query on %s", key)
        finally:
            # Finish the query now: Zenoh tells the client "no more replies" only when the
            # Query is dropped, and a reference kept anywhere (an exception's traceback, say,
            # that the driver keeps as last_error) would leave the client waiting until its
            # timeout.
            query.drop()

    return on_query


def failed(error: str) -> bytes:
    """A ``reply`` with ok false; the reason must not be empty (§5)."""
    return messages.encode_reply(False, error or "refused")


def request_id_of(data: bytes, kind: str) -> str | None:
    """The id of a ``kind`` request that did not decode, if its header has a valid one."""
    try:
        request_id = framing.decode(data, expect=kind).header.get("id")
    except ProtocolError:
        return None
    if isinstance(request_id, str) and re.fullmatch(ID_PATTERN, request_id):
        return request_id
    return None


def quietly(call) -> None:
    try:
        call()
    except Exception:
        log.exception("ignored during shutdown/stop")
