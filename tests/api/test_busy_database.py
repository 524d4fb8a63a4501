"""SQLite's write lock waits at most WAREHOUSE_DB_LOCK_TIMEOUT_SECONDS: a request answers 503 with Retry-After,
a fleet thread retries, and both go on once the lock is free."""

import time
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from api.app import create_app
from api.settings import Settings


@pytest.fixture
def sqlite_url(db_url):
    if not db_url.startswith("sqlite"):
        pytest.skip("the in-process write lock exists on SQLite only")
    return db_url


def test_a_writer_waiting_too_long_gets_503_with_retry_after(sqlite_url, make_fleet_on, hold_writes):
    settings = Settings(database_url=sqlite_url, tick_rate_hz=0.0, environment="test", db_lock_timeout_seconds=0.3, retry_after_seconds=2)
    with TestClient(create_app(settings)) as client:
        fleet = make_fleet_on(client)
        state = client.app.state.warehouse
        holder = hold_writes(state, sqlite_url, 2.0)
        started = time.monotonic()
        r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1})
        waited = time.monotonic() - started
        assert r.status_code == 503, r.text
        assert r.headers["Retry-After"] == "2"
        assert r.json()["field"] is None and "busy" in r.json()["detail"]
        assert "SELECT" not in r.text and "BEGIN" not in r.text
        assert waited < 1.5
        assert client.get("/healthz").status_code == 200  # reads do not wait for the write lock
        holder.join()
        # The fleet thread waited it out too: it is alive, still running, and takes the next task.
        assert state.fleets.get(fleet["id"]) is not None
        r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1})
        assert r.status_code == 201, r.text
        deadline = time.monotonic() + 60
        while client.get(f"/tasks/{r.json()['id']}").json()["status"] != "completed":
            assert time.monotonic() < deadline, "the fleet did not recover"
            time.sleep(0.1)
        assert client.get(f"/fleets/{fleet['id']}").json()["status"] == "running"


@pytest.fixture
def make_fleet_on(policy_bytes):
    def make(client):
        policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()
        r = client.post("/fleets", json={"policy_id": policy["id"], "robots": 1, "humans": 0, "tick_rate_hz": 0})
        assert r.status_code == 201, r.text
        return r.json()

    return make
