"""Running the service: `serve` (what `warehouse serve` and `python -m api` call) and a subprocess helper.

`start_server_process` starts the service in a child process on a free
loopback port and waits for /healthz; the demo, the end-to-end tests and the
load benchmark all use it.
"""

from __future__ import annotations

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

from api.settings import Settings, get_settings


def serve(host: str = "127.0.0.1", port: int = 8000, database_url: str | None = None) -> None:
    """Run the service with uvicorn until interrupted (settings from WAREHOUSE_* variables)."""
    import uvicorn

    from api.app import create_app

    base = get_settings()
    settings = base if database_url is None else Settings(**{**base.model_dump(), "database_url": database_url})
    # h11 refuses (400) a request whose headers exceed this before the app sees it; leave room for the app's own 413.
    uvicorn.run(
        create_app(settings), host=host, port=port, log_level=settings.log_level, ws="websockets-sansio",
        h11_max_incomplete_event_size=settings.max_header_bytes + 64 * 1024,
    )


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
