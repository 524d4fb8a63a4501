"""The HTTP/1.1 protocol `warehouse serve` runs: uvicorn's httptools parser, with a bound on request heads.

httptools (llhttp) parses a request in about half the CPU time of h11, which is most of what a
`POST /tasks` costs the server. But it buffers a request's headers whatever their size (a 5 MB
header was read whole before the app could refuse it), where h11 stops at its
`max_incomplete_event_size`. This protocol counts the bytes received while a request's head is
incomplete and, past `limit`, answers 413 (the app's own answer to headers past
`WAREHOUSE_MAX_HEADER_BYTES`, same body) and closes the connection. The app's limit is checked
first for every head the parser completes; this one stops the heads that never complete. At most
one read (asyncio's read size, 256 KiB) past `limit` is ever held.
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol
from uvicorn.server import ServerState

log = logging.getLogger("api")

HEAD_SLACK = 64 * 1024
"""How far past the app's header limit the server itself reads a request head before refusing it."""


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol, refusing (413, then closing) a request head longer than `limit` bytes."""

    limit: int = 16 * 1024 + HEAD_SLACK
    """Bytes of a request head (request line and headers) read at most; set by `bounded_http_protocol`."""
    app_limit: int = 16 * 1024
    """The app's header limit, named in the refusal."""

    def __init__(
        self, config: Config, server_state: ServerState, app_state: dict[str, Any], _loop: asyncio.AbstractEventLoop | None = None,
    ) -> None:
        super().__init__(config, server_state, app_state, _loop)
        self._head_bytes: int | None = 0  # bytes received since the current request head began; None: not in a head

    def data_received(self, data: bytes) -> None:
        if self._head_bytes is not None:
            self._head_bytes += len(data)
        super().data_received(data)  # may complete the head (on_headers_complete) and more
        if self._head_bytes is not None and self._head_bytes > self.limit and not self.transport.is_closing():
            self._refuse_head()

    def on_headers_complete(self) -> None:
        self._head_bytes = None
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._head_bytes = 0  # what follows on this connection is the next request's head

    def _refuse_head(self) -> None:
        log.warning("refused a request whose head passed %d bytes (from %s)", self.limit, self.client)
        body = json.dumps({"detail": f"the request headers are larger than {self.app_limit} bytes", "field": "headers"}).encode()
        head = [STATUS_LINE[413]]
        for name, value in self.server_state.default_headers:
            head.extend([name, b": ", value, b"\r\n"])
        head.extend([b"content-type: application/json\r\ncontent-length: ", str(len(body)).encode(), b"\r\nconnection: close\r\n\r\n"])
        self.transport.write(b"".join(head) + body)
        self.transport.close()
        self._head_bytes = None


def bounded_http_protocol(max_header_bytes: int) -> type[BoundedHttpToolsProtocol]:
    """The protocol class for uvicorn's `http=`: request heads refused past `max_header_bytes` + `HEAD_SLACK`."""
    return type("BoundedHttpToolsProtocol", (BoundedHttpToolsProtocol,),
                {"limit": max_header_bytes + HEAD_SLACK, "app_limit": max_header_bytes})
