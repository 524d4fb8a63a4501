"""The lease supervisor during faults: a takeover never waits on the frozen owner's row lock, and a database
outage gives a bounded number of log lines (one when it starts, one when it ends, one rate-limited warning),
however many passes fail meanwhile.

The two-process version (real SIGSTOPs, late writes fenced) is tests/e2e/test_faults_takeover.py.
"""

from __future__ import annotations

import logging
import shutil
import time
import warnings
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from sqlalchemy import update

from api.db import Database, DatabaseLimits, upgrade, utcnow
from api.models import FleetRow
from api.services.fleet_runtime import FleetManager
from api.services.supervisor import Supervisor
from api.services.training import TrainingPool
from api.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def _hand_to_a_frozen_peer(client: TestClient, fleet_id: int) -> Any:
    """The fleet as a stopped peer leaves it: owned by `peer`, its lease expired, no thread of this app running it."""
    state = client.app.state.warehouse  # type: ignore[attr-defined]
    assert state.fleets.stop(fleet_id)
    with state.db.transaction() as s:
        s.execute(update(FleetRow).where(FleetRow.id == fleet_id).values(owner="peer", lease_until=utcnow() - timedelta(seconds=1)))
    return state


def _owner(state: Any, fleet_id: int) -> str | None:
    with state.db.session(read_only=True) as s:
        row = s.get(FleetRow, fleet_id)
        assert row is not None
        return row.owner


@pytest.mark.postgres
def test_a_takeover_passes_over_a_row_its_frozen_owner_has_locked(client: TestClient, make_fleet, db_url: str) -> None:  # type: ignore[no-untyped-def]
    if db_url.startswith("sqlite"):
        pytest.skip("row locks are PostgreSQL's: on SQLite a frozen writer holds the whole database's write lock, "
                    "and every wait on it is bounded by the busy timeout (tests/api/test_faults_timeouts.py)")
    import psycopg

    fleet = make_fleet(robots=1, humans=0)
    state = _hand_to_a_frozen_peer(client, fleet["id"])
    peer = psycopg.connect(db_url.replace("postgresql+psycopg://", "postgresql://"), **DatabaseLimits(idle_in_transaction=0.0).pg_connect_args())
    try:
        # The peer frozen inside its fleet write: the row written and locked, not committed.
        peer.execute("UPDATE fleets SET tick = tick + 1 WHERE id = %s AND owner = 'peer'", (fleet["id"],))
        started = time.monotonic()
        state.supervisor.pass_once()
        took = time.monotonic() - started
        assert took < state.settings.db_pg_lock_timeout_seconds / 2, took  # passed over, not waited on
        assert _owner(state, fleet["id"]) == "peer"
        peer.rollback()
        # A task insert of the peer (a key-share lock on the fleet row) does not hold a takeover up.
        peer.execute("INSERT INTO tasks (fleet_id, desk, goal, priority, status, attempts, max_attempts, request_hash, created_at, "
                     "updated_at) VALUES (%s, 0, 0, 0, 'queued', 0, 3, 'x', now(), now())", (fleet["id"],))
        state.supervisor.pass_once()
        assert _owner(state, fleet["id"]) == state.owner
        assert state.fleets.get(fleet["id"]) is not None  # and this process runs it now
    finally:
        peer.close()


@pytest.fixture
def outage(request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[str, Any, Any]]:
    """(url, fail, recover): a real database, and how to take it away and bring it back.

    PostgreSQL: a throwaway cluster of this test's own, stopped and started. SQLite: the database's directory
    moved away (new connections cannot open the file) and moved back."""
    if request.param == "postgresql":
        monkeypatch.syspath_prepend(str(ROOT))
        from benchmarks.faults import postgres_cluster

        try:
            with postgres_cluster() as cluster:
                upgrade(cluster.url)
                yield cluster.url, lambda: cluster.stop("immediate"), cluster.start
        except SystemExit as exc:  # the server binaries are missing
            pytest.fail(str(exc), pytrace=False)
        return
    folder = tmp_path / "db"
    folder.mkdir()
    upgrade(f"sqlite:///{folder / 'warehouse.db'}")
    yield f"sqlite:///{folder / 'warehouse.db'}", lambda: shutil.move(folder, tmp_path / "away"), lambda: shutil.move(tmp_path / "away", folder)


@pytest.mark.parametrize("outage", ["sqlite", "postgresql"], indirect=True)
def test_an_outage_gives_a_bounded_number_of_supervisor_log_lines(outage: tuple[str, Any, Any], caplog: pytest.LogCaptureFixture) -> None:
    url, fail, recover = outage
    settings = Settings(database_url=url, environment="test", lease_seconds=0.15, db_connect_timeout_seconds=2)
    db = Database(url, limits=DatabaseLimits(connect_timeout=2))
    supervisor = Supervisor(db, settings, "me", FleetManager(db, settings, "me"), TrainingPool(settings, "me"))
    caplog.set_level(logging.INFO)
    try:
        assert supervisor.pass_logged()
        fail()
        db.engine.dispose()  # a pooled SQLite connection keeps its open file: only new connections meet the outage
        failed = 0
        down_until = time.monotonic() + 2.0
        while time.monotonic() < down_until:
            failed += not supervisor.pass_logged()
            time.sleep(supervisor.interval)
        assert failed >= 10, failed  # many passes failed ...
        recover()
        deadline = time.monotonic() + 30
        while not supervisor.pass_logged():
            assert time.monotonic() < deadline
            time.sleep(0.2)
    finally:
        db.dispose()
    lines = [r.getMessage() for r in caplog.records if r.name in ("api.supervisor", "api.db")]
    # ... and they gave one "started", one "ended" and one rate-limited warning (its count comes with the next one).
    assert len([m for m in lines if "database outage started: database unreachable" in m]) == 1, lines
    assert len([m for m in lines if "database outage ended: database unreachable for" in m]) == 1, lines
    assert len([m for m in lines if "lease pass skipped (database unreachable)" in m]) == 1, lines
    assert len(lines) == 3, lines
    assert not [r for r in caplog.records if r.exc_info], "no traceback"
