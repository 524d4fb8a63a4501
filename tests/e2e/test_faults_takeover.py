"""Two service processes on one real PostgreSQL: a frozen peer cannot stall the healthy one.

Each phase SIGSTOPs the process that runs the fleet and checks that the other keeps acknowledging tasks
at once, takes the fleet over within the lease (plus, when the frozen process holds the fleet row's lock,
PostgreSQL's idle-in-transaction limit, which ends that transaction), and that the woken process's late
writes are refused by the lease fence:

    (a) plainly (SIGSTOP from outside);
    (c) inside its fleet-write transaction, the fleet row written and locked, not committed;
    (b) inside a task insert, an Idempotency-Key row written and not committed: a retry of that key on the
        healthy process gets a prompt 503 with Retry-After (not a blocked writer).

The freezes inside a transaction use the service's test-only pause points (`api.db.PAUSE_POINTS`, through
`WAREHOUSE_TEST_PAUSE_FILE`). At the end every acknowledged task has completed once and no task was ever
held by two robots.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from api.server import ServerProcess, start_server_process

ROOT = Path(__file__).resolve().parents[2]
LEASE, IDLE_IN_TRANSACTION, LOCK_TIMEOUT = 2.0, 3.0, 1.0
PROMPT = LOCK_TIMEOUT + 1.5
"""The longest a request may take while the peer is frozen (a lock wait is bounded by the lock timeout)."""
TAKEOVER_SLACK = 3.0
"""Beyond the lease (and the idle-in-transaction limit): a supervisor pass (lease / 3) and a loaded machine."""

pytestmark = [pytest.mark.postgres, pytest.mark.slow]


@pytest.fixture
def cluster(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `benchmarks` lives
    from benchmarks.faults import postgres_cluster

    try:
        with postgres_cluster() as c:
            yield c
    except SystemExit as exc:  # the server binaries are missing
        pytest.fail(str(exc), pytrace=False)


def _sql(cluster: Any, query: str, *params: object) -> list[tuple[Any, ...]]:
    import psycopg

    with psycopg.connect(cluster.url.replace("postgresql+psycopg://", "postgresql://"), autocommit=True) as conn:
        return list(conn.execute(query, params).fetchall())  # type: ignore[call-overload]


def _owner(cluster: Any, fleet_id: int) -> str | None:
    owner: str | None = _sql(cluster, "SELECT owner FROM fleets WHERE id = %s", fleet_id)[0][0]
    return owner


def _frozen(server: ServerProcess) -> bool:
    stat = Path(f"/proc/{server.process.pid}/stat").read_text()
    return stat.rsplit(")", 1)[1].split()[0] == "T"


def _wait(predicate: Callable[[], object], timeout: float, what: str) -> float:
    """Seconds until `predicate()` is true; fails after `timeout`."""
    started = time.monotonic()
    while not predicate():
        assert time.monotonic() - started < timeout, f"{what}: not within {timeout} s"
        time.sleep(0.05)
    return time.monotonic() - started


class Clients:
    """Posts tasks (each with its own Idempotency-Key) and remembers what was acknowledged."""

    def __init__(self, fleet_id: int) -> None:
        self.fleet_id = fleet_id
        self.acknowledged: dict[str, int] = {}
        self.n = 0

    def post(self, server: ServerProcess, key: str | None = None, timeout: float = 10.0) -> tuple[int, str | None, float]:
        if key is None:
            self.n += 1
            key = f"task-{self.n}"
        digest = sum(key.encode())  # the same key always has the same body (a retry), different keys vary
        body = {"fleet_id": self.fleet_id, "desk": digest % 2, "goal": digest // 2 % 2}
        started = time.monotonic()
        r = httpx.post(f"{server.url}/tasks", json=body, headers={"Idempotency-Key": key}, timeout=timeout)
        took = time.monotonic() - started
        if r.status_code in (200, 201):
            assert self.acknowledged.setdefault(key, r.json()["id"]) == r.json()["id"], (key, r.text)
        return r.status_code, r.headers.get("Retry-After"), took

    def keep_acknowledging(self, server: ServerProcess, until: Callable[[], bool], timeout: float) -> int:
        """Post to `server` until `until()`: every task is acknowledged promptly. Returns how many."""
        deadline, posted = time.monotonic() + timeout, 0
        while not until():
            assert time.monotonic() < deadline, "the condition was not met while posting"
            status, _, took = self.post(server)
            assert status == 201 and took < PROMPT, (status, took)
            posted += 1
            time.sleep(0.1)
        return posted


def _no_task_on_two_robots(cluster: Any) -> None:
    assert _sql(cluster, "SELECT task_id FROM robots WHERE task_id IS NOT NULL GROUP BY task_id HAVING count(*) > 1") == []
    assert _sql(cluster, "SELECT task_id FROM task_events WHERE status = 'completed' GROUP BY task_id HAVING count(*) > 1") == []


def _ticks(server: ServerProcess, fleet_id: int) -> int:
    tick: int = httpx.get(f"{server.url}/fleets/{fleet_id}", timeout=10).json()["tick"]
    return tick


def test_a_frozen_owner_is_taken_over_and_fenced(cluster: Any, trained_policy_file: Path, tmp_path: Path) -> None:
    env = {"WAREHOUSE_TICK_RATE_HZ": "20", "WAREHOUSE_LOG_LEVEL": "info", "WAREHOUSE_LEASE_SECONDS": str(LEASE),
           "WAREHOUSE_DB_IDLE_IN_TRANSACTION_SECONDS": str(IDLE_IN_TRANSACTION),
           "WAREHOUSE_DB_PG_LOCK_TIMEOUT_SECONDS": str(LOCK_TIMEOUT)}
    pause = {name: tmp_path / f"pause-{name}" for name in "ab"}
    servers = {name: start_server_process(cluster.url, env={**env, "WAREHOUSE_TEST_PAUSE_FILE": str(pause[name])},
                                          log_path=tmp_path / f"server-{name}.log", timeout=90) for name in "ab"}
    a, b = servers["a"], servers["b"]
    try:
        policy = httpx.post(f"{a.url}/policies", files={"file": ("p.npz", trained_policy_file.read_bytes())}, timeout=30).json()
        fleet = httpx.post(f"{a.url}/fleets", json={"policy_id": policy["id"], "robots": 2, "humans": 0}, timeout=30)
        assert fleet.status_code == 201, fleet.text
        fleet_id = fleet.json()["id"]
        owner_a = _owner(cluster, fleet_id)
        # A fleet of B's own, so that both processes have loaded the planner's compiled kernels before any fault.
        other = httpx.post(f"{b.url}/fleets", json={"policy_id": policy["id"], "robots": 1, "humans": 0}, timeout=30)
        assert other.status_code == 201, other.text
        for server, fid in ((a, fleet_id), (b, other.json()["id"])):
            _wait(lambda server=server, fid=fid: _ticks(server, fid) > 0, 120, f"fleet {fid} ticking")  # type: ignore[misc]
        # Stopped again: from now on the only fleet write there is to freeze in is fleet 1's.
        assert httpx.post(f"{b.url}/fleets/{other.json()['id']}/stop", timeout=30).status_code == 200
        clients = Clients(fleet_id)
        for _ in range(3):
            assert clients.post(b)[0] == 201

        # (a) A stopped plainly: B takes the fleet over after the lease and keeps acknowledging meanwhile.
        os.kill(a.process.pid, signal.SIGSTOP)
        started = time.monotonic()
        clients.keep_acknowledging(b, lambda: _owner(cluster, fleet_id) != owner_a, timeout=LEASE + TAKEOVER_SLACK + 5)
        took = time.monotonic() - started
        assert took < LEASE + TAKEOVER_SLACK, took
        owner_b = _owner(cluster, fleet_id)
        tick = _ticks(b, fleet_id)
        _wait(lambda: _ticks(b, fleet_id) > tick, 30, "the fleet ticking on B")
        os.kill(a.process.pid, signal.SIGCONT)
        _wait(lambda: f"fleet {fleet_id}: lease lost" in a.log_text(), 15, "A giving the fleet up")
        _no_task_on_two_robots(cluster)
        assert _owner(cluster, fleet_id) == owner_b

        # (c) B frozen inside its fleet write (the fleet row locked): A acknowledges, then takes the fleet over once
        # PostgreSQL has ended B's transaction; B's late commit is refused and it lets the fleet go.
        pause["b"].write_text("fleet_write")
        clients.keep_acknowledging(a, lambda: _frozen(b), timeout=15)
        started = time.monotonic()
        clients.keep_acknowledging(a, lambda: _owner(cluster, fleet_id) == owner_a, timeout=LEASE + IDLE_IN_TRANSACTION + TAKEOVER_SLACK + 5)
        took = time.monotonic() - started
        assert took < max(LEASE, IDLE_IN_TRANSACTION) + TAKEOVER_SLACK, took
        tick = _ticks(a, fleet_id)
        _wait(lambda: _ticks(a, fleet_id) > tick, 30, "the fleet ticking on A")
        os.kill(b.process.pid, signal.SIGCONT)
        _wait(lambda: f"fleet {fleet_id}: lease lost" in b.log_text(), 15, "B giving the fleet up")
        _no_task_on_two_robots(cluster)
        assert _owner(cluster, fleet_id) == owner_a

        # (b) A frozen inside a task insert (its Idempotency-Key row written, not committed): a retry of that key on
        # B answers 503 with Retry-After at once, other tasks are acknowledged, and B takes the fleet over.
        pause["a"].write_text("task_insert")
        first: dict[str, object] = {}
        poster = threading.Thread(target=lambda: first.update(answer=_answer_or_error(clients, a, "held-key")), daemon=True)
        poster.start()
        _wait(lambda: _frozen(a), 15, "A stopping inside its task insert")
        frozen_at = time.monotonic()
        retries = []
        while time.monotonic() - frozen_at < IDLE_IN_TRANSACTION - LOCK_TIMEOUT - 0.5:
            retries.append(clients.post(b, "held-key"))
            assert clients.post(b)[0] == 201
        # Known intermittent: in some runs the held key is already committed when A is seen frozen (B replays it,
        # 200), so the freeze landed after A's commit rather than inside its insert. B's answer is then right; the
        # rest of the scenario is still checked, and the run is reported as xfail below. The prompt 503 on a key held
        # by an uncommitted insert is checked deterministically in tests/api/test_faults_timeouts.py.
        held_committed = any(s == 200 for s, _, _ in retries)
        if not held_committed:
            assert retries and all(s == 503 and ra == "1" and t < PROMPT for s, ra, t in retries), retries
        clients.keep_acknowledging(b, lambda: _owner(cluster, fleet_id) == owner_b, timeout=LEASE + IDLE_IN_TRANSACTION + TAKEOVER_SLACK + 5)
        took = time.monotonic() - frozen_at
        # Within the lease; or the idle-in-transaction limit, when the stop also caught A's fleet thread inside its write.
        assert took < max(LEASE, IDLE_IN_TRANSACTION) + TAKEOVER_SLACK, took
        _wait(lambda: clients.post(b, "held-key")[0] in (200, 201), IDLE_IN_TRANSACTION + TAKEOVER_SLACK, "the held key freed")
        os.kill(a.process.pid, signal.SIGCONT)
        poster.join(30)
        if not held_committed:
            assert first.get("answer") in (503, "no answer"), first  # A's transaction was ended by the server: not stored
        _wait(lambda: f"fleet {fleet_id}: lease lost" in a.log_text()[a.log_text().find("test pause point task_insert"):], 15,
              "A giving the fleet up again")
        assert _sql(cluster, "SELECT count(*) FROM tasks WHERE idempotency_key = 'held-key'") == [(1,)]

        # Every acknowledged task completes once, on the fleet B runs.
        ids = list(clients.acknowledged.values())
        _wait(lambda: _sql(cluster, "SELECT count(*) FROM tasks WHERE id = ANY(%s) AND status = 'completed'", ids) == [(len(ids),)],
              120, "every acknowledged task completed")
        _no_task_on_two_robots(cluster)
        assert _sql(cluster, "SELECT count(*) FROM tasks") == [(len(ids),)]  # nothing stored twice
        for server in (a, b):
            assert "Traceback" not in server.log_text(), server.log_text()[-3000:]
        if held_committed:
            pytest.xfail("A's pause point fired after its task insert had committed (B replayed the held key): the "
                         "freeze inside an uncommitted insert was not reached in this run; every other check passed")
    finally:
        for server in (a, b):
            if server.process.poll() is None:
                os.kill(server.process.pid, signal.SIGCONT)
            server.stop()


def _answer_or_error(clients: Clients, server: ServerProcess, key: str) -> int | str:
    try:
        return clients.post(server, key, timeout=60)[0]
    except httpx.HTTPError:
        return "no answer"
