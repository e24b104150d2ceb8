"""The link proxy: bytes go both ways through it; a cut closes both ends and refuses new
connections; a restore lets them through again on the same port."""

import socket
import threading

import pytest

from bench.faults.link_proxy import LinkProxy


@pytest.fixture
def echo_server():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=lambda c=conn: [c.sendall(d) for d in iter(lambda: c.recv(4096), b"")],
                             daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    yield server.getsockname()[1]
    server.close()


def _roundtrip(port: int, data: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=2.0) as s:
        s.sendall(data)
        got = b""
        while len(got) < len(data):
            chunk = s.recv(65536)
            if not chunk:
                break
            got += chunk
        return got


def test_bytes_go_both_ways_through_the_proxy(echo_server):
    with LinkProxy(echo_server) as proxy:
        data = bytes(range(256)) * 1000
        assert _roundtrip(proxy.port, data) == data
        assert proxy.accepted == 1


def test_a_cut_closes_open_links_and_refuses_new_ones_until_restored(echo_server):
    with LinkProxy(echo_server) as proxy:
        port = proxy.port
        link = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        link.sendall(b"x")
        assert link.recv(1) == b"x"
        proxy.cut()
        assert proxy.is_cut
        assert link.recv(1) == b""  # the peer went away
        link.close()
        with pytest.raises(OSError):
            socket.create_connection(("127.0.0.1", port), timeout=1.0)
        proxy.restore()
        assert proxy.port == port and not proxy.is_cut
        assert _roundtrip(port, b"again") == b"again"


def test_nothing_behind_the_proxy_closes_the_client_link():
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        dead_port = unused.getsockname()[1]
    with LinkProxy(dead_port) as proxy, socket.create_connection(("127.0.0.1", proxy.port), timeout=2.0) as s:
        assert s.recv(1) == b""


def test_a_bad_target_port_is_refused():
    with pytest.raises(ValueError, match="target_port"):
        LinkProxy(0)
