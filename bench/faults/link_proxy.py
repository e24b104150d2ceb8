"""A loopback TCP proxy whose link a test can cut and restore: the Zenoh link between a client
and a bridge, broken as a network would break it.

    with LinkProxy(bridge_port) as proxy:   # the client connects to proxy.port
        proxy.cut()       # every connection through it closed, new ones refused
        proxy.restore()   # new connections go through again

A cut closes both ends of every connection (each side sees its peer go away) and closes the
listening socket, so that a reconnect is refused as by a host that is down; ``restore`` listens
on the same port again.
"""

from __future__ import annotations

import socket
import threading

__all__ = ["LinkProxy"]

_CHUNK = 65536


class LinkProxy:
    """Forwards ``127.0.0.1:port`` (default: a free port) to ``127.0.0.1:target_port``."""

    def __init__(self, target_port: int, port: int = 0) -> None:
        if not 0 < int(target_port) < 65536:
            raise ValueError(f"target_port must be a TCP port (1-65535), got {target_port!r}")
        self.target_port = int(target_port)
        self._lock = threading.Lock()
        self._connections: set[socket.socket] = set()
        self._listener: socket.socket | None = None
        self._closed = False
        self.port = port
        self.accepted = 0  # connections forwarded since the start
        self._listen()

    # -- what a test does ------------------------------------------------------------------------
    @property
    def is_cut(self) -> bool:
        return self._listener is None

    def cut(self) -> None:
        """Close every connection and stop listening until ``restore``."""
        with self._lock:
            listener, self._listener = self._listener, None
            connections, self._connections = self._connections, set()
        if listener is not None:
            _close(listener)
        for connection in connections:
            _close(connection)

    def restore(self) -> None:
        """Listen again on the same port (a no-op when not cut)."""
        if self.is_cut and not self._closed:
            self._listen()

    def close(self) -> None:
        self._closed = True
        self.cut()

    def __enter__(self) -> LinkProxy:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- forwarding ------------------------------------------------------------------------------
    def _listen(self) -> None:
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(16)
        self.port = listener.getsockname()[1]
        with self._lock:
            self._listener = listener
        threading.Thread(target=self._accept, args=(listener,), name="link-proxy-accept", daemon=True).start()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return  # cut or closed
            try:
                upstream = socket.create_connection(("127.0.0.1", self.target_port), timeout=2.0)
                upstream.settimeout(None)
            except OSError:
                _close(client)  # nothing behind the proxy: the client sees a refused link
                continue
            with self._lock:
                if self._listener is not listener:  # cut while connecting
                    _close(client), _close(upstream)
                    return
                self._connections |= {client, upstream}
                self.accepted += 1
            for source, sink in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(source, sink), name="link-proxy-pump", daemon=True).start()

    def _pump(self, source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(_CHUNK):
                sink.sendall(data)
        except OSError:
            pass
        # One side ended: so does the other (a half-open link is not what a network leaves).
        with self._lock:
            self._connections -= {source, sink}
        _close(source), _close(sink)


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()
