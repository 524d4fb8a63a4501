"""Every database wait is bounded: a peer that holds a written transaction open (a frozen process) cannot
stall this one. A request that needs its lock answers 503 with Retry-After within the lock timeout, the
other requests go on being acknowledged, and on PostgreSQL the server itself ends the frozen peer's
session after `idle_in_transaction_session_timeout`, releasing what it held.
"""

from __future__ import annotations

import sqlite3
import time
import warnings
from collections.abc import Iterator

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from api.app import create_app
from api.db import DatabaseLimits, utcnow
from api.schemas import TaskCreate
from api.services.tasks import _request_hash
from api.settings import Settings

LOCK_TIMEOUT = 1.0


@pytest.fixture
def bounded_client(db_url: str) -> Iterator[TestClient]:
    settings = Settings(database_url=db_url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0,
                        db_pg_lock_timeout_seconds=LOCK_TIMEOUT, sqlite_busy_timeout_seconds=LOCK_TIMEOUT)
    with TestClient(create_app(settings)) as c:
        yield c


def _fleet(client: TestClient, policy_bytes: bytes) -> dict[str, int]:
    policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()
    r = client.post("/fleets", json={"policy_id": policy["id"], "robots": 1, "humans": 0, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    fleet: dict[str, int] = r.json()
    return fleet


def _timed_post(client: TestClient, body: dict[str, int], key: str | None) -> tuple[int, str | None, float]:
    started = time.monotonic()
    r = client.post("/tasks", json=body, headers={"Idempotency-Key": key} if key else {})
    return r.status_code, r.headers.get("Retry-After"), time.monotonic() - started


def test_an_idempotency_key_held_by_an_uncommitted_insert_gets_a_prompt_503(bounded_client: TestClient, policy_bytes: bytes,
                                                                              db_url: str) -> None:
    client = bounded_client
    fleet = _fleet(client, policy_bytes)
    body = {"fleet_id": fleet["id"], "desk": 0, "goal": 1}
    digest = _request_hash(TaskCreate.model_validate(body))
    now = utcnow()
    if db_url.startswith("sqlite"):
        # Another process holding SQLite's write lock in a transaction that wrote and did not commit.
        peer: object = sqlite3.connect(db_url.removeprefix("sqlite:///"), isolation_level=None)
        assert isinstance(peer, sqlite3.Connection)
        peer.execute("BEGIN IMMEDIATE")
        peer.execute("INSERT INTO tasks (fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash, "
                     "created_at, updated_at) VALUES (?, 0, 1, 0, 'queued', 0, 3, 'held', ?, ?, ?)",
                     (fleet["id"], digest, now.replace(tzinfo=None).isoformat(" "), now.replace(tzinfo=None).isoformat(" ")))
    else:
        import psycopg

        # A peer service's connection (its timeouts are the service's), inside a transaction that inserted the key.
        dsn = db_url.replace("postgresql+psycopg://", "postgresql://")
        peer = psycopg.connect(dsn, **{**DatabaseLimits(idle_in_transaction=0.0).pg_connect_args()})
        assert isinstance(peer, psycopg.Connection)
        peer.execute("INSERT INTO tasks (fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash, "
                     "created_at, updated_at) VALUES (%s, 0, 1, 0, 'queued', 0, 3, 'held', %s, %s, %s)", (fleet["id"], digest, now, now))
    try:
        status, retry_after, took = _timed_post(client, body, "held")
        assert (status, retry_after) == (503, "1")
        assert took < LOCK_TIMEOUT + 4.0, took
        if not db_url.startswith("sqlite"):
            # On PostgreSQL only the key's row is locked: other tasks are acknowledged meanwhile, at once.
            statuses = [_timed_post(client, {**body, "desk": 1}, None) for _ in range(3)]
            assert all(s == 201 and t < LOCK_TIMEOUT for s, _, t in statuses), statuses
            statuses = [_timed_post(client, body, "held") for _ in range(2)]
            assert all(s == 503 and t < LOCK_TIMEOUT + 4.0 for s, _, t in statuses), statuses
        peer.commit()
    finally:
        peer.close()
    # Committed: the key names the peer's task, and the request is answered with it.
    r = client.post("/tasks", json=body, headers={"Idempotency-Key": "held"})
    assert r.status_code == 200, r.text
    assert client.post("/tasks", json=body).status_code == 201


@pytest.mark.postgres
def test_postgresql_ends_a_frozen_peers_transaction_and_its_lock(bounded_client: TestClient, policy_bytes: bytes, db_url: str) -> None:
    if db_url.startswith("sqlite"):
        pytest.skip("idle_in_transaction_session_timeout is PostgreSQL's (SQLite has no server to end a session)")
    import psycopg

    client = bounded_client
    fleet = _fleet(client, policy_bytes)
    body = {"fleet_id": fleet["id"], "desk": 0, "goal": 1}
    peer = psycopg.connect(db_url.replace("postgresql+psycopg://", "postgresql://"),
                           **DatabaseLimits(idle_in_transaction=1.0).pg_connect_args())
    now = utcnow()
    peer.execute("INSERT INTO tasks (fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash, "
                 "created_at, updated_at) VALUES (%s, 0, 1, 0, 'queued', 0, 3, 'frozen', 'x', %s, %s)", (fleet["id"], now, now))
    try:
        time.sleep(2.0)  # the peer is "stopped": idle inside its transaction past the limit
        r = client.post("/tasks", json=body, headers={"Idempotency-Key": "frozen"})
        assert r.status_code == 201, r.text  # its insert was rolled back by the server: the key is free
        with pytest.raises(psycopg.Error, match="idle-in-transaction timeout"):  # the peer's late commit is refused
            peer.execute("SELECT 1")
            peer.commit()
    finally:
        peer.close()


def test_the_timeouts_reach_the_server_and_their_errors_are_503s(db_url: str) -> None:
    """Each connection carries the limits; the error past one is classified busy (503) or unreachable (503)."""
    from sqlalchemy import text

    from api.db import Database, database_failure
    from api.logs import BUSY

    db = Database(db_url, limits=DatabaseLimits(statement_timeout=0.3, pg_lock_timeout=0.2, idle_in_transaction=4.0,
                                               sqlite_busy_timeout=0.2))
    try:
        if db_url.startswith("sqlite"):
            with db.engine.connect() as conn:
                assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 200
                assert conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar() == 200
                assert conn.exec_driver_sql("PRAGMA journal_size_limit").scalar() == 4 * 1024 * 1024
            holder = sqlite3.connect(db_url.removeprefix("sqlite:///"), isolation_level=None)
            holder.execute("BEGIN IMMEDIATE")
            try:
                started = time.monotonic()
                with pytest.raises(Exception) as raised, db.engine.connect() as conn:
                    conn.execution_options(warehouse_lock_timeout=5.0)
                    with conn.begin():  # another process holds the write lock: SQLite's busy timeout ends the wait
                        pass
                assert time.monotonic() - started < 3.0
            finally:
                holder.rollback()
                holder.close()
            assert database_failure(raised.value) == (BUSY, "OperationalError: database is locked")
            assert db.checkpoint() is not None and db.checkpoint()[0] == 0  # type: ignore[index]
        else:
            with db.engine.connect() as conn:
                shown = {name: conn.execute(text(f"SHOW {name}")).scalar() for name in
                         ("lock_timeout", "statement_timeout", "idle_in_transaction_session_timeout")}
                assert shown == {"lock_timeout": "200ms", "statement_timeout": "300ms", "idle_in_transaction_session_timeout": "4s"}
                with pytest.raises(Exception) as raised:
                    conn.execute(text("SELECT pg_sleep(2)"))
            failure = database_failure(raised.value)
            assert failure is not None and failure[0] == BUSY and "statement timeout" in failure[1]
    finally:
        db.dispose()
