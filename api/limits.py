"""Request size limits, enforced before a route runs: headers and bodies past their limit are answered 413.

A body is counted as it arrives (a missing or lying Content-Length changes
nothing), so an oversized one is never held in memory whole. Policy uploads
(POST /policies) have their own, larger limit.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.errors import BodyTooLarge
from api.settings import Settings

MULTIPART_SLACK = 64 * 1024
"""Room for a multipart body's boundaries and form fields beside the policy file itself."""


class SizeLimits:
    """ASGI middleware: 413 for headers larger than `max_header_bytes` or bodies larger than their limit."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    def _body_limit(self, scope: Scope) -> int:
        if scope.get("method") == "POST" and scope.get("path", "").rstrip("/") == "/policies":
            return self.settings.max_upload_bytes + MULTIPART_SLACK
        return self.settings.max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        header_bytes = sum(len(k) + len(v) for k, v in scope.get("headers", ()))
        if header_bytes > self.settings.max_header_bytes:
            await self._refuse(scope, receive, send, f"the request headers are larger than {self.settings.max_header_bytes} bytes", "headers")
            return
        if scope["type"] == "websocket":
            await self.app(scope, receive, send)
            return
        limit = self._body_limit(scope)
        declared = dict(scope.get("headers", ())).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await self._refuse(scope, receive, send, f"the request body is larger than {limit} bytes", "body")
            return
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, counted, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, detail: str, field: str) -> None:
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1009, "reason": detail[:120]})
            return
        body = json.dumps({"detail": f"{field}: {detail}", "field": field}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
