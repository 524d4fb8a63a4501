"""The HTTP/1.1 protocol `warehouse serve` runs: uvicorn's httptools parser, with a bound on request heads.

httptools (llhttp) parses a request in about half the CPU time of h11, which is most of what a
`POST /tasks` costs the server. But it buffers a request's headers whatever their size (a 5 MB
header was read whole before the app could refuse it), where h11 stops at its
`max_incomplete_event_size`. This protocol counts the bytes received while a request's head is
incomplete and, past `limit`, answers 413 (the app's own answer to headers past
`WAREHOUSE_MAX_HEADER_BYTES`, same body) and closes the connection. The app's limit is checked
first for every head the parser completes; this one stops the heads that never complete. At most
one read (asyncio's read size, 256 KiB) past `limit` is ever held.

Slow clients are bounded in time and number too. A request head must arrive within `head_timeout`
seconds of the connection being made (or of the previous answer being sent), and its body within
`body_timeout` seconds of its head: past either the request is answered 408 and the connection closed
(a connection that has sent nothing of a new head is closed silently). uvicorn's own keep-alive timer
restarts with every byte received, so a client sending a header line every few seconds, or a body a
byte a second, would otherwise hold its connection (and a request thread waiting for the body) as long
as it likes. And one client address may hold at most `max_per_client` connections at once; one more is
answered 429 with Retry-After and closed.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable
from typing import Any

from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol
from uvicorn.server import ServerState

from api.logs import RateLimitedLog

log = logging.getLogger("api")
_rate_limited = RateLimitedLog(log, every=30.0)
"""Slow or too many connections come in floods: one line of each kind per 30 s, with the count of the others."""

HEAD_SLACK = 64 * 1024
"""How far past the app's header limit the server itself reads a request head before refusing it."""


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol, refusing (413, then closing) a request head longer than `limit` bytes."""

    limit: int = 16 * 1024 + HEAD_SLACK
    """Bytes of a request head (request line and headers) read at most; set by `bounded_http_protocol`."""
    app_limit: int = 16 * 1024
    """The app's header limit, named in the refusal."""
    head_timeout: float = 10.0
    """Seconds a request head may take, from the connection (or the previous answer)."""
    body_timeout: float = 60.0
    """Seconds a request body may take, from the end of its head."""
    max_per_client: int = 256
    """Connections one client address may hold at once."""
    per_client: dict[str, int] = {}  # noqa: RUF012 - one table per protocol class (`bounded_http_protocol` makes each its own)
    """Open connections of each client address (the event loop's thread is the only one to touch it)."""

    def __init__(
        self, config: Config, server_state: ServerState, app_state: dict[str, Any], _loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        super().__init__(config, server_state, app_state, _loop)
        self._head_bytes: int | None = 0  # bytes received since the current request head began; None: not in a head
        self._timer: asyncio.TimerHandle | None = None  # the head or body deadline running now
        self._address: str | None = None  # the client address counted in `per_client`

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        address = self.client[0] if self.client else None
        if address is not None:
            count = self.per_client.get(address, 0)
            if count >= self.max_per_client:
                _rate_limited.log(logging.WARNING, "connections", "refused a connection from %s: it already has %d open", address, count)
                self._answer_and_close(429, f"connection: too many connections from this address (at most {self.max_per_client} at once)",
                                       "connection", extra=b"retry-after: 1\r\n")
                return
            self.per_client[address] = count + 1
            self._address = address
        self._start_timer(self.head_timeout, self._head_timed_out)

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timer()
        if self._address is not None:
            left = self.per_client.get(self._address, 1) - 1
            if left > 0:
                self.per_client[self._address] = left
            else:
                self.per_client.pop(self._address, None)
            self._address = None
        super().connection_lost(exc)

    def _start_timer(self, seconds: float, callback: Callable[[], None]) -> None:
        self._cancel_timer()
        self._timer = self.loop.call_later(seconds, callback)

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _head_timed_out(self) -> None:
        self._timer = None
        if self.transport.is_closing():
            return
        if not self._head_bytes:  # nothing of a new request: an idle connection, closed without an answer
            self.transport.close()
            return
        _rate_limited.log(logging.WARNING, "slow head", "closed a connection from %s: its request head took longer than %g s",
                          self.client, self.head_timeout)
        self._answer_and_close(408, f"headers: the request head did not arrive within {self.head_timeout:g} s", "headers")

    def _body_timed_out(self) -> None:
        self._timer = None
        if self.transport.is_closing():
            return
        _rate_limited.log(logging.WARNING, "slow body", "closed a connection from %s: its request body took longer than %g s",
                          self.client, self.body_timeout)
        if self.cycle is not None and self.cycle.response_started:
            self.transport.close()  # an answer is on its way already: only the connection can end
            return
        self._answer_and_close(408, f"body: the request body did not arrive within {self.body_timeout:g} s", "body")

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():  # the next request's head may take this long, idle time included
            self._start_timer(self.head_timeout, self._head_timed_out)

    def handle_websocket_upgrade(self) -> None:
        self._cancel_timer()  # the WebSocket protocol takes the connection over
        super().handle_websocket_upgrade()

    def data_received(self, data: bytes) -> None:
        if self._head_bytes is not None:
            self._head_bytes += len(data)
        super().data_received(data)  # may complete the head (on_headers_complete) and more
        if self._head_bytes is not None and self._head_bytes > self.limit and not self.transport.is_closing():
            self._refuse_head()

    def on_headers_complete(self) -> None:
        self._head_bytes = None
        self._start_timer(self.body_timeout, self._body_timed_out)
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        self._cancel_timer()  # the request is in; the head timer starts again once it is answered
        super().on_message_complete()
        self._head_bytes = 0  # what follows on this connection is the next request's head

    def _refuse_head(self) -> None:
        log.warning("refused a request whose head passed %d bytes (from %s)", self.limit, self.client)
        self._answer_and_close(413, f"the request headers are larger than {self.app_limit} bytes", "headers")

    def _answer_and_close(self, status: int, detail: str, field: str, extra: bytes = b"") -> None:
        """Write an error answer (the app's JSON error body) straight to the transport, then close it."""
        self._cancel_timer()
        body = json.dumps({"detail": detail, "field": field}).encode()
        head = [STATUS_LINE[status]]
        for name, value in self.server_state.default_headers:
            head.extend([name, b": ", value, b"\r\n"])
        head.extend([b"content-type: application/json\r\ncontent-length: ", str(len(body)).encode(), b"\r\n", extra,
                     b"connection: close\r\n\r\n"])
        self.transport.write(b"".join(head) + body)
        self.transport.close()
        self._head_bytes = None


def bounded_http_protocol(
    max_header_bytes: int, *, head_timeout: float = 10.0, body_timeout: float = 60.0, max_per_client: int = 256,
) -> type[BoundedHttpToolsProtocol]:
    """The protocol class for uvicorn's `http=`: request heads refused past `max_header_bytes` + `HEAD_SLACK`,
    heads and bodies given `head_timeout` and `body_timeout` seconds, `max_per_client` connections an address."""
    return type("BoundedHttpToolsProtocol", (BoundedHttpToolsProtocol,),
                {"limit": max_header_bytes + HEAD_SLACK, "app_limit": max_header_bytes, "head_timeout": head_timeout,
                 "body_timeout": body_timeout, "max_per_client": max_per_client, "per_client": {}})
