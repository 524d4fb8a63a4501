"""Task intake in batches: tasks that arrive together are stored in one transaction, each request is
answered only once its task is committed, and a batch answers each request as a request alone would."""

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timedelta

import pytest
from sqlalchemy import create_engine, event, func, select, text

from api.errors import Conflict, Invalid, NotFound
from api.models import TaskEventRow, TaskRow
from api.schemas import TaskCreate, TaskDetail
from api.services import tasks as service


def _writer_commits(state) -> list[int]:  # type: ignore[no-untyped-def]
    """A list that grows by one for every commit of the intake's writer threads (SQLite; on PostgreSQL the
    writers' batches go through psycopg directly: see `_inserting_transactions`)."""
    commits: list[int] = []

    @event.listens_for(state.db.engine, "commit")
    def _count(_conn) -> None:  # type: ignore[no-untyped-def]
        if threading.current_thread().name.startswith("task-writer"):
            commits.append(1)

    return commits


def _inserting_transactions(conn, task_ids: list[int]) -> int:  # type: ignore[no-untyped-def]
    """PostgreSQL: how many transactions stored the `queued` events of `task_ids` (each event is stored with
    its task and never updated, so its xmin is the id of the transaction that stored both)."""
    return int(conn.scalar(text(
        "SELECT count(DISTINCT xmin::text) FROM task_events WHERE status = 'queued' AND task_id = ANY(:ids)"), {"ids": task_ids}))


def test_concurrent_tasks_are_committed_together_and_each_before_its_answer(client, make_fleet, db_url, hold_writes):
    fleet = make_fleet(robots=1, humans=0)
    state = client.app.state.warehouse
    commits = _writer_commits(state)
    observer = create_engine(db_url)  # another connection: sees only what is committed
    n = 24

    def post(i: int) -> tuple[int, bool, bool]:
        r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": i % 3, "goal": (i + 1) % 3, "priority": i % 2})
        assert r.status_code == 201, r.text
        task_id = r.json()["id"]
        with observer.connect() as conn:  # the answer is in: the task and its `queued` event must be stored
            stored = conn.scalar(select(TaskRow.desk).where(TaskRow.id == task_id)) == i % 3
            event_stored = conn.scalar(select(func.count()).where(TaskEventRow.task_id == task_id, TaskEventRow.status == "queued")) == 1
        return task_id, stored, event_stored

    try:
        holder = hold_writes(state, db_url, 1.0)
        with ThreadPoolExecutor(n) as pool:
            results = list(pool.map(post, range(n)))
        holder.join()
        ids = [task_id for task_id, _, _ in results]
        if state.db.engine.dialect.name == "postgresql":
            with observer.connect() as conn:
                transactions = _inserting_transactions(conn, ids)
        else:
            transactions = len(commits)
    finally:
        observer.dispose()
    assert len(set(ids)) == n
    assert all(stored and event_stored for _, stored, event_stored in results)
    # The requests queued while the writer waited were stored by a few transactions, not one each.
    assert 1 <= transactions <= n // 3, transactions
    details = [client.get(f"/tasks/{i}").json() for i in ids]
    assert all(d["events"][0]["status"] == "queued" and d["events"][0]["note"] == "accepted" for d in details)


def test_a_batch_answers_each_request_as_if_it_were_alone(client, make_fleet, settings, row_counts):
    fleet = make_fleet(robots=1, humans=0)
    # Stopped, so that no dispatch adds an event of its own between the counts (tasks still go to a stopped fleet).
    assert client.post(f"/fleets/{fleet['id']}/stop").status_code == 200
    state = client.app.state.warehouse
    ok = TaskCreate(fleet_id=fleet["id"], desk=0, goal=1)
    other = TaskCreate(fleet_id=fleet["id"], desk=1, goal=2)
    before = row_counts()
    results = service.store_tasks(state.db, [
        (ok, "k1"),
        (TaskCreate(fleet_id=9999, desk=0, goal=0), None),  # no such fleet
        (TaskCreate(fleet_id=fleet["id"], desk=99, goal=0), None),  # no such desk
        (ok, "k1"),  # the same key and body again, in the same transaction
        (other, "k1"),  # the same key, another body
        (other, None),
    ], settings)
    first, created = results[0]
    assert created and first.status == "queued"
    assert isinstance(results[1], NotFound) and results[1].field == "fleet_id"
    assert isinstance(results[2], Invalid) and results[2].field == "desk" and "desk 99" in results[2].detail
    assert results[3] == (first, False)
    assert isinstance(results[4], Conflict) and results[4].field == "Idempotency-Key"
    last, created = results[5]
    assert created and last.id != first.id and (last.desk, last.goal) == (1, 2)
    after = row_counts()
    assert after["tasks"] == before["tasks"] + 2 and after["task_events"] == before["task_events"] + 2
    # And through HTTP the key keeps its meaning: the first task (200), or 409 for another body.
    again = client.post("/tasks", json=ok.model_dump(), headers={"Idempotency-Key": "k1"})
    assert again.status_code == 200 and again.json()["id"] == first.id
    assert client.post("/tasks", json=other.model_dump(), headers={"Idempotency-Key": "k1"}).status_code == 409


def test_a_failing_batch_is_stored_request_by_request(client, make_fleet, monkeypatch, hold_writes):
    """A batch that ends in an error (here: a constraint another process could break meanwhile) is
    rolled back whole and stored again one request at a time: each gets its own answer."""
    fleet = make_fleet(robots=1, humans=0)
    state = client.app.state.warehouse
    real = service.store_tasks
    failed: list[int] = []

    def store_tasks(db, requests, settings, lock_timeout=None, pg=None):  # type: ignore[no-untyped-def]
        if len(requests) > 1:
            failed.append(len(requests))
            raise RuntimeError("a batch that cannot be stored")
        return real(db, requests, settings, lock_timeout, pg)

    monkeypatch.setattr(service, "store_tasks", store_tasks)
    holder = hold_writes(state, str(state.db.url), 0.5)
    bodies = [{"fleet_id": fleet["id"], "desk": i % 3, "goal": 0} for i in range(8)] + [{"fleet_id": 4242, "desk": 0, "goal": 0}]
    with ThreadPoolExecutor(len(bodies)) as pool:
        answers = list(pool.map(lambda b: client.post("/tasks", json=b), bodies))
    holder.join()
    assert failed, "the requests were never stored together"
    assert [a.status_code for a in answers] == [201] * 8 + [404]
    assert answers[-1].json()["field"] == "fleet_id"
    assert len({a.json()["id"] for a in answers[:8]}) == 8


def test_reads_of_one_batch_each_get_their_task(client, make_fleet):
    fleet = make_fleet(robots=1, humans=0)
    state = client.app.state.warehouse
    ids = [client.post("/tasks", json={"fleet_id": fleet["id"], "desk": i, "goal": 0}).json()["id"] for i in range(3)]
    found = service.task_details(state.db, [ids[2], 2**31 - 1, ids[0], ids[2]])
    assert isinstance(found[0], TaskDetail) and found[0].id == ids[2] and found[0].desk == 2
    assert isinstance(found[1], NotFound) and found[1].field == "task_id"
    assert found[2].id == ids[0] and found[3] == found[0]
    assert [e.status for e in found[0].events] == ["queued", *[e.status for e in found[0].events[1:]]]
    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda i: client.get(f"/tasks/{i}"), [*ids, 2**31 - 1] * 2))
    assert [a.status_code for a in answers] == [200, 200, 200, 404] * 2
    assert [a.json().get("id") for a in answers[:3]] == ids


def test_a_request_waits_for_the_write_lock_no_longer_than_the_timeout_from_its_arrival(db_url, policy_bytes, hold_writes):
    """SQLite: requests that queue behind a batch waiting for the write lock are refused (503) once
    they have waited the lock timeout themselves, not the writer's wait plus theirs."""
    if not db_url.startswith("sqlite"):
        pytest.skip("the in-process write lock exists on SQLite only")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient

    from api.app import create_app
    from api.settings import Settings

    settings = Settings(database_url=db_url, tick_rate_hz=0.0, environment="test", db_lock_timeout_seconds=0.6)
    with TestClient(create_app(settings)) as client:
        policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()
        fleet = client.post("/fleets", json={"policy_id": policy["id"], "robots": 1, "humans": 0, "tick_rate_hz": 0}).json()
        state = client.app.state.warehouse
        holder = hold_writes(state, db_url, 3.0)

        def post(delay: float) -> tuple[int, float]:
            time.sleep(delay)
            started = time.monotonic()
            r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1})
            return r.status_code, time.monotonic() - started

        with ThreadPoolExecutor(3) as pool:
            answers = list(pool.map(post, [0.0, 0.3, 0.45]))
        holder.join()
        assert [status for status, _ in answers] == [503] * 3
        assert all(waited < 1.2 for _, waited in answers), answers  # 0.6 s each, not 1.2 s or more
        assert client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).status_code == 201


def test_served_connections_send_without_waiting_for_acks():
    """The served socket is TCP with Nagle's algorithm off on every connection: an answer's body, written
    after its headers, goes out at once instead of waiting for the client's delayed ACK (40 ms on Linux)."""
    import asyncio
    import socket

    from api.server import listen_socket

    sock = listen_socket("127.0.0.1", 0)
    try:
        assert sock.proto == socket.IPPROTO_TCP
        port = sock.getsockname()[1]

        async def served_nodelay() -> int:
            flags: list[int] = []

            async def on_connect(_reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
                flags.append(writer.get_extra_info("socket").getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))
                writer.close()

            server = await asyncio.start_server(on_connect, sock=sock)
            async with server:
                _, writer = await asyncio.open_connection("127.0.0.1", port)
                for _ in range(100):
                    if flags:
                        break
                    await asyncio.sleep(0.02)
                writer.close()
            return flags[0]

        assert asyncio.run(served_nodelay()) != 0
    finally:
        sock.close()


def test_the_serving_process_freezes_its_long_lived_heap(settings, policy_bytes, wait_until):
    """A full garbage collection walks every tracked object with the GIL held (100-200 ms of no answers
    with the start-up heap and numba's kernels); the serving process freezes them after start-up and
    after a fleet's first tick, so that collections only walk what came later."""
    import gc
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fastapi.testclient import TestClient

    from api import app as app_module

    app = app_module.create_app(settings)
    app.state.freeze_gc = True  # what api.server.serve sets
    gc.unfreeze()
    app_module._first_tick_frozen.clear()
    try:
        with TestClient(app) as client:
            after_start = gc.get_freeze_count()
            assert after_start > 10_000
            policy = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()
            fleet = client.post("/fleets", json={"policy_id": policy["id"], "robots": 1, "humans": 0, "tick_rate_hz": 0}).json()
            wait_until(lambda: client.get(f"/fleets/{fleet['id']}").json()["tick"] > 0, timeout=30)
            wait_until(app_module._first_tick_frozen.is_set, timeout=30)
            assert gc.get_freeze_count() > after_start
    finally:
        gc.unfreeze()
        app_module._first_tick_frozen.clear()


def test_a_batch_without_keys_stores_the_valid_tasks_and_refuses_the_others(client, make_fleet, settings, row_counts):
    """On PostgreSQL such a batch is one statement; the answers must be those of requests made one by one."""
    fleet = make_fleet(robots=1, humans=0)
    # Stopped, so that no dispatch adds an event of its own between the counts (tasks still go to a stopped fleet).
    assert client.post(f"/fleets/{fleet['id']}/stop").status_code == 200
    state = client.app.state.warehouse
    before = row_counts()
    bodies = [
        TaskCreate(fleet_id=fleet["id"], desk=0, goal=1, priority=3),
        TaskCreate(fleet_id=4242, desk=0, goal=0),
        TaskCreate(fleet_id=fleet["id"], desk=7, goal=0),
        TaskCreate(fleet_id=fleet["id"], desk=2, goal=0, priority=-1),
        TaskCreate(fleet_id=fleet["id"], desk=0, goal=9),
    ]
    results = service.store_tasks(state.db, [(b, None) for b in bodies], settings)
    assert [type(r).__name__ for r in results] == ["tuple", "NotFound", "Invalid", "tuple", "Invalid"]
    assert results[4].field == "goal" and results[2].field == "desk" and results[1].field == "fleet_id"
    stored = [results[0][0], results[3][0]]
    assert stored[0].id != stored[1].id and all(r[1] for r in (results[0], results[3]))
    after = row_counts()
    assert after["tasks"] == before["tasks"] + 2 and after["task_events"] == before["task_events"] + 2
    for task, body in zip(stored, (bodies[0], bodies[3]), strict=True):
        detail = client.get(f"/tasks/{task.id}").json()
        assert (detail["desk"], detail["goal"], detail["priority"], detail["fleet_id"]) == (body.desk, body.goal, body.priority, body.fleet_id)
        assert detail["events"][0]["status"] == "queued" and detail["events"][0]["note"] == "accepted"
        assert detail["max_attempts"] == settings.max_attempts and detail["attempts"] == 0
        assert abs(datetime.fromisoformat(detail["created_at"]) - task.created_at) < timedelta(milliseconds=1)


def test_the_intake_replaces_a_postgresql_connection_that_broke(client, make_fleet, db_url):
    """PostgreSQL: each intake thread keeps its own connection; one that the server ended (a restart, an
    administrator) fails its batch, which is then stored one by one, and the thread opens a new one."""
    state = client.app.state.warehouse
    if state.db.engine.dialect.name != "postgresql":
        pytest.skip("the intake threads keep their own connections on PostgreSQL only")
    fleet = make_fleet(robots=1, humans=0)
    body = {"fleet_id": fleet["id"], "desk": 0, "goal": 1}
    ids = [client.post("/tasks", json=body).json()["id"] for _ in range(6)]  # every writer and reader has its connection now
    assert [client.get(f"/tasks/{i}").status_code for i in ids] == [200] * 6
    own = [conn.info.backend_pid for conn in state.intake._connections._all if not conn.closed]
    assert own
    observer = create_engine(db_url)
    try:
        with observer.connect() as conn:
            ended = conn.scalar(text("SELECT count(*) FROM (SELECT pg_terminate_backend(pid) AS ok FROM unnest(CAST(:pids AS integer[])) AS pid) t "
                                     "WHERE ok"), {"pids": own})
        assert ended == len(own)
        after = [client.post("/tasks", json=body) for _ in range(6)]
        assert [r.status_code for r in after] == [201] * 6, [r.text for r in after]
        assert [client.get(f"/tasks/{r.json()['id']}").status_code for r in after] == [200] * 6
        with observer.connect() as conn:
            stored = conn.scalar(select(func.count()).select_from(TaskRow).where(TaskRow.id.in_([r.json()["id"] for r in after])))
        assert stored == 6
    finally:
        observer.dispose()
    assert not set(own) & {conn.info.backend_pid for conn in state.intake._connections._all if not conn.closed}
