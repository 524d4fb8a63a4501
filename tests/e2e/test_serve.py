"""`python -m api` / `warehouse serve` as a process: the port first, then the start-up lines, then the app."""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx

from api.server import describe_database, free_port, public_url
from warehouse.layout import default_layout


def _env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """This process's environment without any WAREHOUSE_* setting, plus `extra`."""
    return {**{k: v for k, v in os.environ.items() if not k.startswith("WAREHOUSE_")}, **(extra or {})}


def _serve(*args: str, env: dict[str, str] | None = None, cwd: Path | None = None, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "api", *args], env=_env(env), cwd=cwd,
        capture_output=True, text=True, timeout=timeout,
    )


def _owner_and_tick(db: Path, fleet_id: int) -> tuple[str | None, int]:
    with sqlite3.connect(db) as conn:
        owner, tick = conn.execute("SELECT owner, tick FROM fleets WHERE id = ?", (fleet_id,)).fetchone()
    return owner, int(tick)


def test_a_port_in_use_fails_at_once_with_one_line_before_touching_the_database(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        db = tmp_path / "never.db"
        started = time.monotonic()
        result = _serve("--port", str(port), "--database-url", f"sqlite:///{db}")
        elapsed = time.monotonic() - started
    assert result.returncode == 1
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == [f"error: cannot listen on 127.0.0.1:{port}: port {port} is already in use "
                     "(another `warehouse serve`?); stop it or choose another --port"], result.stderr
    assert not db.exists(), "the database was opened (or migrated) although the port was taken"
    assert elapsed < 30


def test_warehouse_serve_says_the_same_one_line(tmp_path: Path) -> None:
    warehouse = Path(sys.executable).with_name("warehouse")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run(
            [str(warehouse), "serve", "--port", str(port), "--database-url", f"sqlite:///{tmp_path / 'never.db'}"],
            env=_env(), capture_output=True, text=True, timeout=60,
        )
    assert result.returncode == 1
    assert [line for line in result.stderr.splitlines() if line.strip()] == [
        f"error: cannot listen on 127.0.0.1:{port}: port {port} is already in use "
        "(another `warehouse serve`?); stop it or choose another --port"
    ], result.stderr
    assert not (tmp_path / "never.db").exists()


def test_a_second_serve_on_a_used_port_takes_no_fleet_over(start_server, tmp_path: Path) -> None:
    db = tmp_path / "shared.db"
    first = start_server(f"sqlite:///{db}", WAREHOUSE_INSTANCE_NAME="api-main")
    with httpx.Client(base_url=first.url, timeout=10) as api:
        layout = api.post("/layouts", json={"text": default_layout().text}).json()
        fleet = api.post("/fleets", json={"planner": "baseline", "layout_id": layout["id"], "robots": 1, "humans": 1, "tick_rate_hz": 20}).json()
        owner_before, tick_before = _owner_and_tick(db, fleet["id"])
        port = first.url.rsplit(":", 1)[1]
        # Same database, same instance name (as a second `make demo` or a compose restart would have):
        # the old bug was that it took the fleet over before failing on the port.
        result = _serve("--port", port, env={"WAREHOUSE_DATABASE_URL": f"sqlite:///{db}", "WAREHOUSE_INSTANCE_NAME": "api-main"})
        assert result.returncode == 1 and "already in use" in result.stderr
        # The fleet's tick reaches the database with its next snapshot (every WAREHOUSE_SNAPSHOT_SECONDS).
        deadline = time.monotonic() + 10.0
        owner_after, tick_after = _owner_and_tick(db, fleet["id"])
        while tick_after <= tick_before and time.monotonic() < deadline:
            time.sleep(0.2)
            owner_after, tick_after = _owner_and_tick(db, fleet["id"])
        assert owner_after == owner_before == "api-main"
        assert tick_after > tick_before, "the first service stopped ticking its fleet"
        assert api.get("/healthz").status_code == 200
        assert api.get(f"/fleets/{fleet['id']}").json()["status"] == "running"


def _start_and_read_until_ready(args: list[str], env: dict[str, str], cwd: Path, timeout: float = 60.0) -> list[str]:
    """Start the service, collect its log lines until the ready line, then stop it (SIGTERM)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "api", *args], env=_env(env), cwd=cwd,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))
            if "ready: dashboard" in line or time.monotonic() > deadline:
                break
    finally:
        proc.terminate()
        proc.wait(15)
    return lines


def test_start_up_lines_name_the_database_file_auth_and_the_urls(tmp_path: Path) -> None:
    port = free_port()
    # The default database URL (sqlite:///./warehouse.db), relative to the folder the service starts in.
    lines = _start_and_read_until_ready(["--port", str(port)], {"WAREHOUSE_LOG_LEVEL": "info"}, tmp_path)
    text = "\n".join(lines)
    url = f"http://127.0.0.1:{port}"
    assert f"listening on {url}" in text
    assert f"database: SQLite file {(tmp_path / 'warehouse.db').resolve()}" in text
    assert "auth: off" in text
    assert "migrations run: database schema upgraded from an empty database to" in text
    assert f"ready: dashboard {url}/ · API docs {url}/docs (ReDoc {url}/redoc) · metrics {url}/metrics" in text
    assert " INFO " in lines[0] and lines[0][:4].isdigit()


def test_json_start_up_lines_with_auth_on(tmp_path: Path) -> None:
    port = free_port()
    env = {"WAREHOUSE_LOG_LEVEL": "info", "WAREHOUSE_LOG_FORMAT": "json", "WAREHOUSE_API_KEY": "startup-key-123",
           "WAREHOUSE_DATABASE_URL": f"sqlite:///{tmp_path / 'j.db'}"}
    lines = _start_and_read_until_ready(["--port", str(port)], env, tmp_path)
    records = [json.loads(line) for line in lines]  # every line is JSON, uvicorn's too
    messages = [r["message"] for r in records]
    assert any(m.startswith("auth: on") for m in messages), messages
    assert all({"time", "level", "logger", "message"} <= r.keys() for r in records)
    assert not any("\\u001b" in line or "\x1b" in line for line in lines), "terminal colours in a JSON log"
    assert "startup-key-123" not in "\n".join(lines)


def test_the_database_password_is_never_printed(tmp_path: Path) -> None:
    # An unreachable PostgreSQL: the start-up lines come before the first connection.
    result = _serve("--port", str(free_port()), env={
        "WAREHOUSE_DATABASE_URL": "postgresql+psycopg://warehouse:pa55word@127.0.0.1:1/warehouse", "WAREHOUSE_LOG_LEVEL": "info",
    }, cwd=tmp_path)
    out = result.stdout + result.stderr
    assert "database: postgresql+psycopg://warehouse:***@127.0.0.1:1/warehouse" in out
    assert "pa55word" not in out


def test_describe_database_and_public_url() -> None:
    assert describe_database("sqlite://") == "SQLite in memory (nothing is kept after the service stops)"
    assert describe_database("sqlite:////var/lib/w.db") == "SQLite file /var/lib/w.db"
    assert describe_database("postgresql+psycopg://u:p%40ss@db/w") == "postgresql+psycopg://u:***@db/w"
    assert public_url("0.0.0.0", 80) == "http://127.0.0.1:80"
    assert public_url("::1", 8000) == "http://[::1]:8000"
