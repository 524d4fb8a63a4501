"""Request heads on the real server (uvicorn with httptools): one past the app's limit gets the app's 413;
one that never ends is refused by the server while it arrives, not read whole, and the server goes on serving."""

from __future__ import annotations

import json
import select
import socket
import time
from urllib.parse import urlsplit

import httpx

from api.http_protocol import HEAD_SLACK

MAX_HEADER_BYTES = 4096
CHUNK = 16 * 1024
HUGE = 5 * 1024 * 1024


def _connect(url: str) -> socket.socket:
    parts = urlsplit(url)
    sock = socket.create_connection((parts.hostname, parts.port), timeout=10)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, CHUNK)  # keep what the kernel buffers small
    return sock


def _read_answer(sock: socket.socket) -> tuple[int, dict[str, str], bytes]:
    """One answer (a Content-Length body); the socket's timeout bounds the wait."""
    data = b""
    while b"\r\n\r\n" not in data:
        more = sock.recv(65536)
        assert more, f"the connection closed before an answer: {data!r}"
        data += more
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {name.strip().lower(): value.strip() for name, _, value in (line.partition(":") for line in lines[1:])}
    while len(body) < int(headers["content-length"]):
        more = sock.recv(65536)
        assert more
        body += more
    return int(lines[0].split()[1]), headers, body


def _send_endless_head(sock: socket.socket) -> int:
    """Send a request line and one header that grows chunk by chunk, never ending it, until the server answers
    (or HUGE bytes are sent); returns the bytes sent."""
    sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Padding: ")
    sent = 0
    while sent < HUGE:
        readable, _, _ = select.select([sock], [], [], 0.0)
        if readable:
            break
        try:
            sock.sendall(b"x" * CHUNK)
        except (BrokenPipeError, ConnectionResetError):  # the server closed: its answer is in our receive buffer
            break
        sent += CHUNK
        time.sleep(0.001)
    return sent


def test_a_head_that_never_ends_is_refused_while_it_arrives_and_the_server_serves_on(start_server):
    server = start_server(WAREHOUSE_MAX_HEADER_BYTES=str(MAX_HEADER_BYTES))

    # Past the app's limit but within the server's: the app's 413, on a connection that stays usable.
    with httpx.Client(base_url=server.url, timeout=10) as http:
        r = http.get("/healthz", headers={"X-Padding": "x" * (MAX_HEADER_BYTES + 1000)})
        assert r.status_code == 413 and r.json()["field"] == "headers", r.text
        assert http.get("/healthz").status_code == 200

    # A head that never ends, after a first request on the same keep-alive connection.
    with _connect(server.url) as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        status, _, _ = _read_answer(sock)
        assert status == 200
        sent = _send_endless_head(sock)
        assert sent < HUGE, "the server read a 5 MB request head without answering"
        # The server answered after the limit and at most a few reads more (kernel buffers included).
        assert sent < MAX_HEADER_BYTES + HEAD_SLACK + 1024 * 1024, sent
        status, headers, body = _read_answer(sock)
        assert status == 413 and headers["connection"] == "close", (status, headers)
        assert json.loads(body) == {"detail": f"the request headers are larger than {MAX_HEADER_BYTES} bytes", "field": "headers"}
        assert sock.recv(65536) == b""  # and closed the connection

    # A large body after small headers, in one write (the server reads it together with the head), is a body.
    with _connect(server.url) as sock:
        body = json.dumps({"text": "x" * (300 * 1024)}).encode()
        sock.sendall(b"POST /layouts HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: "
                     + str(len(body)).encode() + b"\r\n\r\n" + body)
        status, _, answer = _read_answer(sock)
        assert status == 422 and json.loads(answer)["field"] == "text", answer[:300]  # too many cells: read as a layout

    # And the server goes on serving.
    with httpx.Client(base_url=server.url, timeout=10) as http:
        assert http.get("/healthz").status_code == 200
        layouts = http.get("/layouts")
        assert layouts.status_code == 200, layouts.text
    assert "refused a request whose head passed" in server.log_text()
