"""Slow clients are bounded, with real sockets against a live server: a request head sent a line at a time
(slowloris) and a body sent a byte at a time get 408 within the limits and are closed, an idle connection
is closed, and one address past its connection bound gets 429; meanwhile the others are served at once.
"""

from __future__ import annotations

import socket
import threading
import time
from urllib.parse import urlsplit

import httpx
import pytest

HEAD_TIMEOUT, BODY_TIMEOUT, PER_CLIENT = 2.0, 2.0, 6


@pytest.fixture
def server(start_server):  # type: ignore[no-untyped-def]
    return start_server(WAREHOUSE_HTTP_HEAD_TIMEOUT_SECONDS=str(HEAD_TIMEOUT), WAREHOUSE_HTTP_BODY_TIMEOUT_SECONDS=str(BODY_TIMEOUT),
                        WAREHOUSE_MAX_CONNECTIONS_PER_CLIENT=str(PER_CLIENT))


def _connect(url: str) -> socket.socket:
    parts = urlsplit(url)
    sock = socket.create_connection((parts.hostname, parts.port), timeout=15)
    return sock


def _read_all(sock: socket.socket) -> bytes:
    chunks = []
    while True:
        try:
            chunk = sock.recv(65536)
        except (ConnectionResetError, TimeoutError):
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks)


def _trickle(sock: socket.socket, pieces: list[bytes], every: float, stop: threading.Event) -> None:
    for piece in pieces:
        if stop.wait(every):
            return
        try:
            sock.sendall(piece)
        except OSError:  # closed by the server: what the test expects
            return


def _slow_request(url: str, first: bytes, pieces: list[bytes]) -> tuple[bytes, float, list[float]]:
    """Send `first`, then `pieces` one every 0.5 s; the answer, how long it took, and others' latencies meanwhile."""
    sock = _connect(url)
    stop = threading.Event()
    started = time.monotonic()
    sock.sendall(first)
    sender = threading.Thread(target=_trickle, args=(sock, pieces, 0.5, stop), daemon=True)
    sender.start()
    latencies = []
    with httpx.Client(base_url=url, timeout=10) as other:
        for _ in range(3):
            t = time.monotonic()
            assert other.get("/healthz").status_code == 200
            latencies.append(time.monotonic() - t)
    answer = _read_all(sock)
    took = time.monotonic() - started
    stop.set()
    sock.close()
    sender.join(5)
    return answer, took, latencies


def test_a_slowloris_head_gets_408_within_the_head_timeout(server) -> None:  # type: ignore[no-untyped-def]
    answer, took, latencies = _slow_request(server.url, b"GET /healthz HTTP/1.1\r\nHost: x\r\n", [b"X-Slow: 1\r\n"] * 60)
    assert answer.startswith(b"HTTP/1.1 408 "), answer[:200]
    assert b'"field": "headers"' in answer
    assert HEAD_TIMEOUT - 0.2 <= took < HEAD_TIMEOUT + 2.0, took
    assert max(latencies) < 1.0, latencies


def test_a_body_at_one_byte_a_second_gets_408_within_the_body_timeout(server) -> None:  # type: ignore[no-untyped-def]
    body = b'{"fleet_id": 1, "desk": 0, "goal": 0, "priority": 0}'
    head = (b"POST /tasks HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: " + str(len(body)).encode()
            + b"\r\n\r\n")
    answer, took, latencies = _slow_request(server.url, head, [bytes([b]) for b in body])
    assert answer.startswith(b"HTTP/1.1 408 "), answer[:200]
    assert b'"field": "body"' in answer
    assert BODY_TIMEOUT - 0.2 <= took < BODY_TIMEOUT + 2.0, took
    assert max(latencies) < 1.0, latencies


def test_an_idle_connection_is_closed_after_the_head_timeout(server) -> None:  # type: ignore[no-untyped-def]
    sock = _connect(server.url)
    started = time.monotonic()
    assert _read_all(sock) == b""  # closed without an answer: it asked nothing
    assert HEAD_TIMEOUT - 0.2 <= time.monotonic() - started < HEAD_TIMEOUT + 2.0
    sock.close()


def test_one_address_past_its_connection_bound_gets_429(server) -> None:  # type: ignore[no-untyped-def]
    held = [_connect(server.url) for _ in range(PER_CLIENT)]
    try:
        time.sleep(0.3)  # accepted by the server
        extra = _connect(server.url)
        extra.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        answer = _read_all(extra)
        extra.close()
        assert answer.startswith(b"HTTP/1.1 429 "), answer[:200]
        assert b"retry-after: 1" in answer.lower()
    finally:
        for sock in held:
            sock.close()
    time.sleep(0.3)
    assert httpx.get(f"{server.url}/healthz", timeout=5).status_code == 200  # the bound counts open connections only
