"""Running the service: `serve` (what `warehouse serve` and `python -m api` call) and a subprocess helper.

`start_server_process` starts the service in a child process on a free
loopback port and waits for /healthz; the demo, the end-to-end tests and the
load benchmark all use it.
"""

from __future__ import annotations

import errno
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import httpx

from api.settings import Settings

GIL_SWITCH_SECONDS = 0.001
"""How long a thread may keep the GIL while another waits for it, in the serving process (Python's default: 0.005)."""

log = logging.getLogger("api")


def serve(host: str = "127.0.0.1", port: int = 8000, database_url: str | None = None) -> None:
    """Run the service with uvicorn until interrupted (settings from WAREHOUSE_* variables).

    The listening socket is bound first: a port already in use ends the process
    (SystemExit with a one-line message) before any migration runs or any fleet
    is taken over. Raises `api.startup.StartupError` (one line) for a bad setting,
    a database that stays unreachable, or an SQLite database on a full disk.
    """
    import uvicorn

    from api.app import create_app
    from api.http_protocol import bounded_http_protocol
    from api.logs import configure_logging
    from api.startup import check_database_url, check_sqlite_disk, load_settings, wait_for_database

    # Bad settings and an unreachable database end here with one line (StartupError), not in uvicorn.
    settings = load_settings() if database_url is None else load_settings(database_url=database_url)
    check_database_url(settings.database_url)
    configure_logging(settings.log_level, settings.log_format)
    sock = listen_socket(host, port)
    try:
        url = public_url(host, sock.getsockname()[1])
        for line in startup_lines(settings, url):
            log.info(line)
        wait_for_database(settings.database_url, on_retry=lambda n, why: print(
            f"database not reachable yet (attempt {n}): {why}; retrying", file=sys.stderr, flush=True))
        check_sqlite_disk(settings.database_url)  # a full disk ends here, in one line, not in a migration's traceback
        app = create_app(settings)
        app.state.public_url = url
        app.state.freeze_gc = True  # see api.app.freeze_long_lived_objects
        # A fleet's thread computing a tick holds the GIL; the event loop and the request threads each wait for it at
        # every hand-over, by default up to 5 ms each. At 1 ms a request (several hand-overs) waits less behind a tick.
        sys.setswitchinterval(GIL_SWITCH_SECONDS)
        # httptools, with request heads bounded (413) past the app's own header limit plus some room, heads and bodies
        # bounded in time (408) and connections per client address in number (429): see api.http_protocol.
        config = uvicorn.Config(app, log_config=None, log_level=settings.log_level, ws="websockets-sansio",
                                http=bounded_http_protocol(settings.max_header_bytes, head_timeout=settings.http_head_timeout_seconds,
                                                           body_timeout=settings.http_body_timeout_seconds,
                                                           max_per_client=settings.max_connections_per_client))
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()


def listen_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to host:port and listening, or SystemExit with one line saying why not."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # IPPROTO_TCP, not the default 0: asyncio turns Nagle's algorithm off (TCP_NODELAY) only on the connections
    # of a socket that says it is TCP. With it on, the body of an answer, written after its headers, waited for
    # the client's delayed ACK: 40 ms added to every request.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    # As uvicorn does: a restarted service may reuse a port whose old connections linger in TIME_WAIT.
    # (On Linux this never lets two processes listen on one port.)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        raise SystemExit(f"error: cannot listen on {host}:{port}: {_bind_reason(exc, port)}") from None
    except OverflowError:
        sock.close()
        raise SystemExit(f"error: cannot listen on {host}:{port}: a port is a number from 0 to 65535") from None
    return sock


def _bind_reason(exc: OSError, port: int) -> str:
    if exc.errno == errno.EADDRINUSE:
        return f"port {port} is already in use (another `warehouse serve`?); stop it or choose another --port"
    if exc.errno == errno.EACCES:
        return "permission denied (ports below 1024 need root)"
    if exc.errno == errno.EADDRNOTAVAIL:
        return "that address is not one of this machine's"
    if isinstance(exc, socket.gaierror):
        return f"unknown host ({exc.strerror})"
    return exc.strerror or str(exc)


def public_url(host: str, port: int) -> str:
    """The base URL to print for a service listening on host:port (loopback for the wildcard addresses)."""
    shown = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "[::1]"}.get(host, f"[{host}]" if ":" in host else host)
    return f"http://{shown}:{port}"


def describe_database(url: str) -> str:
    """The database URL with its password hidden; for SQLite, the absolute path of the file."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        parsed = make_url(url)
    except ArgumentError:
        return "an unparseable WAREHOUSE_DATABASE_URL (not shown: it may hold a password)"
    if parsed.get_backend_name() == "sqlite":
        name = parsed.database
        if not name or name == ":memory:":
            return "SQLite in memory (nothing is kept after the service stops)"
        return f"SQLite file {Path(name).expanduser().resolve()}"
    return parsed.render_as_string(hide_password=True)


def startup_lines(settings: Settings, url: str) -> list[str]:
    """What the service says before it starts: where it listens, its database, whether a key is needed."""
    from api.app import VERSION

    auth = (
        "on: every endpoint but /healthz, the dashboard and the docs needs the API key (X-API-Key or Authorization: Bearer)"
        if settings.api_key is not None
        else "off unless named keys exist (warehouse keys create): WAREHOUSE_API_KEY is not set"
    )
    return [
        f"warehouse service {VERSION} listening on {url}",
        f"database: {describe_database(settings.database_url)}",
        f"auth: {auth}",
    ]


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class ServerProcess:
    """A service running in a child process."""

    process: subprocess.Popen[bytes]
    url: str
    log_path: Path | None = None
    _log: IO[bytes] | None = field(default=None, repr=False)

    def stop(self, timeout: float = 15.0) -> int:
        """SIGTERM (a clean shutdown), then SIGKILL if it does not go."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._close()
        return self.process.returncode

    def kill(self) -> int:
        """SIGKILL: no shutdown code runs (what a crash looks like)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait()
        self._close()
        return self.process.returncode

    def _close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path is not None and self.log_path.exists() else ""

    def __enter__(self) -> ServerProcess:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def start_server_process(
    database_url: str,
    *,
    port: int | None = None,
    host: str = "127.0.0.1",
    env: dict[str, str] | None = None,
    log_path: str | Path | None = None,
    timeout: float = 60.0,
) -> ServerProcess:
    """Start `python -m api` on `host:port` (a free port when None) and wait until /healthz answers."""
    port = port if port is not None else free_port(host)
    child_env = {**os.environ, **(env or {}), "WAREHOUSE_DATABASE_URL": database_url}
    log_file: IO[bytes] | None = open(log_path, "ab") if log_path is not None else None  # noqa: SIM115 - closed by ServerProcess
    proc = subprocess.Popen(
        [sys.executable, "-m", "api", "--host", host, "--port", str(port)],
        env=child_env,
        stdout=log_file if log_file is not None else subprocess.DEVNULL,
        stderr=subprocess.STDOUT if log_file is not None else subprocess.DEVNULL,
    )
    server = ServerProcess(proc, f"http://{host}:{port}", Path(log_path) if log_path is not None else None, log_file)
    deadline = time.monotonic() + timeout
    while True:
        if proc.poll() is not None:
            server._close()
            raise RuntimeError(f"the service exited with code {proc.returncode} before answering /healthz\n{server.log_text()[-4000:]}")
        try:
            if httpx.get(f"{server.url}/healthz", timeout=1.0).status_code == 200:
                return server
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            server.kill()
            raise RuntimeError(f"the service did not answer /healthz within {timeout:.0f} s\n{server.log_text()[-4000:]}")
        time.sleep(0.1)
