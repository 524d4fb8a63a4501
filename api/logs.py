"""The service's log lines: a timestamp, a level, the logger and the message; JSON lines on request.

`configure_logging` is called once by the process that serves (`api.server.serve`),
never by `create_app`, so tests and embedding programs keep their own logging.
uvicorn's loggers propagate to the same handler, and a filter blanks any
`api_key=` query parameter before a line is written (the browser's WebSocket
can only send the key in the URL, and access lines print URLs).
"""

from __future__ import annotations

import json
import logging
import sys
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any, Literal, TextIO

LogFormat = Literal["text", "json"]

# Attributes every LogRecord has; anything else on a record came from `extra=` and goes into the JSON line.
# (uvicorn adds `color_message`, the message with terminal colours: not for a log file.)
_STANDARD = frozenset(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {"message", "asctime", "taskName", "color_message"}


def _timestamp(record: logging.LogRecord) -> str:
    return datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class TextFormatter(logging.Formatter):
    """`2024-05-01T12:00:00.123Z INFO    api.fleets: fleet 3 started ...`"""

    def format(self, record: logging.LogRecord) -> str:
        line = f"{_timestamp(record)} {record.levelname:<7} {record.name}: {record.getMessage()}"
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


class JsonFormatter(logging.Formatter):
    """One JSON object a line: time, level, logger, message, the record's extra fields, and any exception."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "time": _timestamp(record),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        for key, value in vars(record).items():
            if key not in _STANDARD and not key.startswith("_"):
                entry[key] = value if isinstance(value, str | int | float | bool | type(None)) else str(value)
        if record.exc_info:
            entry["exception"] = self.formatException(record.exc_info)
        return json.dumps(entry, ensure_ascii=False)


def level_number(level: str) -> int:
    """`info` → logging.INFO; uvicorn's `trace` counts as DEBUG; unknown names are refused."""
    name = level.strip().upper()
    if name == "TRACE":
        return logging.DEBUG
    number = logging.getLevelName(name)
    if not isinstance(number, int):
        raise ValueError(f"unknown log level {level!r} (expected critical, error, warning, info, debug or trace)")
    return number


def configure_logging(level: str = "info", fmt: LogFormat = "text", stream: TextIO | None = None) -> None:
    """Send every logger (ours, uvicorn's, alembic's) to one handler on `stream` (stderr by default)."""
    handler = logging.StreamHandler(stream if stream is not None else sys.stderr)
    handler.setFormatter(JsonFormatter() if fmt == "json" else TextFormatter())
    from api.security import RedactSecrets

    handler.addFilter(RedactSecrets())  # every logger through this handler, not only uvicorn's
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level_number(level))
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access", "uvicorn.asgi"):
        logger = logging.getLogger(name)
        logger.handlers.clear()
        logger.propagate = True
    # Alembic narrates every migration context at INFO; the service logs one line per upgrade itself.
    logging.getLogger("alembic").setLevel(max(logging.WARNING, root.level))


UNREACHABLE, BUSY, DISK_FULL = "database unreachable", "database busy", "disk full"
"""The kinds of database failure answered with 503 (see `api.errors.database_failure`)."""


class RateLimitedLog:
    """Log lines of one kind at most once every `every` seconds: the first at once, then a count of the others.

    A burst of the same failure (every request of an outage, every write on a full disk) gives one line
    an operator can find, and then one line per period saying how many more there were, instead of one
    line (or traceback) per request.
    """

    def __init__(self, logger: logging.Logger, every: float = 30.0, clock: Callable[[], float] | None = None) -> None:
        self.logger = logger
        self.every = every
        self._clock = clock if clock is not None else time.monotonic
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def log(self, level: int, kind: str, message: str, *args: object) -> bool:
        """Log `message % args` under `kind` unless a line of that kind was logged less than `every` s ago; True if logged."""
        now = self._clock()
        with self._lock:
            last = self._last.get(kind)
            if last is not None and now - last < self.every:
                self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
                return False
            self._last[kind] = now
            skipped = self._suppressed.pop(kind, 0)
        if skipped:
            self.logger.log(level, message + " (and %d more of this kind in the last %.0f s)", *args, skipped, now - last if last is not None else 0.0)
        else:
            self.logger.log(level, message, *args)
        return True


class OutageLog:
    """One warning when the database becomes unavailable (or its disk full), one when it is back, with how long.

    `failed(kind, reason)` is called by every request or thread that met the failure, `succeeded()` by
    whatever next reached the database; only the first failure of an outage and the first success after
    it write a line. `succeeded()` costs one attribute read while nothing is wrong.
    """

    def __init__(self, logger: logging.Logger) -> None:
        self.logger = logger
        self._lock = threading.Lock()
        self.since: float | None = None
        self.kind: str | None = None
        self.failures = 0

    def failed(self, kind: str, reason: str) -> None:
        with self._lock:
            self.failures += 1
            if self.since is not None:
                return
            self.since, self.kind = time.monotonic(), kind
        self.logger.warning("database outage started: %s (%s); answering 503 until it is back", kind, reason)

    def succeeded(self, wrote: bool = True) -> None:
        """Something reached the database; `wrote`: it wrote (only that ends a full-disk outage)."""
        if self.since is None or (not wrote and self.kind == DISK_FULL):
            return
        with self._lock:
            if self.since is None:
                return
            lasted, kind, failures = time.monotonic() - self.since, self.kind, self.failures
            self.since, self.kind, self.failures = None, None, 0
        self.logger.warning("database outage ended: %s for %.1f s (%d requests or attempts refused meanwhile)", kind, lasted, failures)

    @property
    def ongoing(self) -> bool:
        return self.since is not None
