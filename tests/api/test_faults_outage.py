"""A database that goes away answers every request 503 with Retry-After, reads included, and logs one line
when the outage starts and one when it ends; the service answers 2xx again once the database is back.

PostgreSQL: a throwaway cluster of this test's own, stopped (`pg_ctl stop -m fast` and `-m immediate`) and
started again while the app runs. SQLite: the driver's own error (sqlite3.OperationalError) raised where the
intake reads, as a failing disk raises it.
"""

from __future__ import annotations

import logging
import sqlite3
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from api.app import create_app
from api.db import upgrade
from api.services import tasks as task_service
from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cluster(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """The fault suite's throwaway PostgreSQL cluster (`benchmarks.faults.postgres_cluster`), migrated;
    the test may stop and start it."""
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `benchmarks` lives
    from benchmarks.faults import postgres_cluster

    try:
        with postgres_cluster() as c:
            upgrade(c.url)
            yield c
    except SystemExit as exc:  # the server binaries are missing
        pytest.fail(str(exc), pytrace=False)


def _outage_lines(caplog: pytest.LogCaptureFixture) -> tuple[list[str], list[str]]:
    messages = [r.getMessage() for r in caplog.records if r.name == "api.db"]
    return [m for m in messages if "outage started" in m], [m for m in messages if "outage ended" in m]


def _requests(client: TestClient, fleet_id: int, task_id: int, key: str) -> list[tuple[str, int, str | None]]:
    """One of each kind of request (status, Retry-After)."""
    answers = []
    for name, call in [
        ("GET /tasks/{id}", lambda: client.get(f"/tasks/{task_id}")),
        ("POST /tasks", lambda: client.post("/tasks", json={"fleet_id": fleet_id, "desk": 1, "goal": 1}, headers={"Idempotency-Key": key})),
        ("GET /tasks", lambda: client.get("/tasks?limit=5")),
        ("GET /fleets/{id}", lambda: client.get(f"/fleets/{fleet_id}")),
        ("GET /healthz", lambda: client.get("/healthz")),
    ]:
        r = call()
        answers.append((name, r.status_code, r.headers.get("Retry-After")))
    return answers


@pytest.mark.postgres
@pytest.mark.parametrize("mode", ["fast", "immediate"])
def test_every_request_answers_503_while_postgresql_is_down(cluster: Any, policy_bytes: bytes, mode: str,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    settings = Settings(database_url=cluster.url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0, db_connect_timeout_seconds=2)
    caplog.set_level(logging.INFO)
    with TestClient(create_app(settings)) as client:
        policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()
        fleet = client.post("/fleets", json={"policy_id": policy["id"], "robots": 2, "humans": 0, "tick_rate_hz": 0}).json()
        task = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 0}, headers={"Idempotency-Key": "before"})
        assert task.status_code == 201, task.text
        assert client.get(f"/tasks/{task.json()['id']}").status_code == 200

        cluster.stop(mode)
        during: list[tuple[str, int, str | None]] = []
        down_until = time.monotonic() + 3.0
        while time.monotonic() < down_until:
            during += _requests(client, fleet["id"], task.json()["id"], "during")
        cluster.start()

        assert during
        assert {status for _, status, _ in during} == {503}, [a for a in during if a[1] != 503][:5]
        assert all(retry == "1" for _, _, retry in during)
        # Back: every request answers 2xx again within a few seconds (connections are replaced as they fail).
        deadline = time.monotonic() + 30.0
        while True:
            after = _requests(client, fleet["id"], task.json()["id"], "during")
            if all(200 <= status < 300 for _, status, _ in after):
                break
            assert all(status == 503 for _, status, _ in after), after
            assert time.monotonic() < deadline, after
            time.sleep(0.2)
    started, ended = _outage_lines(caplog)
    assert len(started) == 1, started
    assert len(ended) == 1, ended
    assert "database unreachable" in started[0] and "database unreachable for" in ended[0]
    tracebacks = [r for r in caplog.records if r.exc_info and r.name.startswith("api") and r.levelno >= logging.WARNING]
    assert not tracebacks, [r.getMessage() for r in tracebacks][:3]


def test_a_driver_error_from_the_intake_answers_503_on_both_databases(client: TestClient, make_fleet, monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
                                                                      caplog: pytest.LogCaptureFixture) -> None:
    """The intake's reads run on the driver's own connections: its errors are not SQLAlchemy's, and still answer 503."""
    fleet = make_fleet(robots=1, humans=0)
    task = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 0}).json()
    real = task_service.task_details
    import psycopg

    errors: list[Exception] = [sqlite3.OperationalError("disk I/O error"), psycopg.OperationalError("connection refused")]
    caplog.set_level(logging.INFO)
    for error in errors:
        def failing(*_args: object, _error: Exception = error, **_kwargs: object) -> object:
            raise _error

        monkeypatch.setattr(task_service, "task_details", failing)
        answers = [client.get(f"/tasks/{task['id']}") for _ in range(5)]
        assert [r.status_code for r in answers] == [503] * 5
        assert all(r.headers["Retry-After"] == "1" for r in answers)
        assert answers[0].json() == {"detail": "the database is unreachable; retry later", "field": None}
        monkeypatch.setattr(task_service, "task_details", real)
        assert client.get(f"/tasks/{task['id']}").status_code == 200
    started, ended = _outage_lines(caplog)
    # Each failure began an outage that ended when the database answered again (on PostgreSQL, where only the
    # intake's reads are made to fail, the fleet's own connections may end one early, and the next read begins another).
    assert len(started) >= len(errors) and len(ended) == len(started), (started, ended)
    warnings_503 = [r for r in caplog.records if "answering 503" in r.getMessage() or "task reads failed" in r.getMessage()]
    assert len(warnings_503) <= 2 * len(errors), [r.getMessage() for r in warnings_503]  # rate-limited: not one per request


def test_the_rate_limited_log_writes_the_first_line_and_then_a_count() -> None:
    from api.logs import RateLimitedLog

    now = [0.0]
    records: list[str] = []

    class Capture(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    logger = logging.getLogger("test.rate_limited")
    logger.addHandler(Capture())
    logger.setLevel(logging.INFO)
    limited = RateLimitedLog(logger, every=10.0, clock=lambda: now[0])
    for step in range(25):  # one line a second, for 25 s, of one kind; another kind once
        now[0] = float(step)
        limited.log(logging.WARNING, "a", "kind a: %s", step)
    limited.log(logging.WARNING, "b", "kind b")
    assert records == ["kind a: 0", "kind a: 10 (and 9 more of this kind in the last 10 s)",
                       "kind a: 20 (and 9 more of this kind in the last 10 s)", "kind b"]
