"""POST /tasks/batch: up to 1,000 tasks in one transaction, all or none, each item with its own idempotency key."""

import asyncio
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from sqlalchemy import create_engine, func, select

from api.models import TaskEventRow, TaskRow
from api.schemas import MAX_BATCH_TASKS
from warehouse.client import ApiError, AsyncClient, Client, SubmittedTask


def _items(fleet_id: object, n: int, **extra: object) -> list[dict[str, object]]:
    return [{"fleet_id": fleet_id, "desk": i % 2, "goal": (i + 1) % 2, "priority": i % 3, **extra} for i in range(n)]


def _stopped_fleet(client, make_fleet) -> dict[str, object]:  # type: ignore[no-untyped-def]
    """A fleet that does not dispatch (its tasks stay queued, so their rows can be compared with the answers)."""
    fleet = make_fleet(robots=1, humans=0)
    r = client.post(f"/fleets/{fleet['id']}/stop")
    assert r.status_code == 200, r.text
    return fleet


def test_a_batch_is_stored_in_order_with_a_queued_event_each(client, make_fleet, db_url):
    fleet = _stopped_fleet(client, make_fleet)
    r = client.post("/tasks/batch", json={"tasks": _items(fleet["id"], 50)})
    assert r.status_code == 201, r.text
    tasks = r.json()["tasks"]
    assert [(t["desk"], t["goal"], t["priority"]) for t in tasks] == [(i % 2, (i + 1) % 2, i % 3) for i in range(50)]
    assert all(t["created"] and t["status"] == "queued" for t in tasks)
    ids = [t["id"] for t in tasks]
    assert len(set(ids)) == 50
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            rows = {r.id: (r.desk, r.goal, r.priority) for r in conn.execute(select(TaskRow).where(TaskRow.id.in_(ids)))}
            events = conn.scalar(select(func.count()).where(TaskEventRow.task_id.in_(ids), TaskEventRow.status == "queued"))
    finally:
        engine.dispose()
    assert rows == {t["id"]: (t["desk"], t["goal"], t["priority"]) for t in tasks}
    assert events == 50
    # Each is what GET /tasks/{id} shows.
    detail = client.get(f"/tasks/{ids[7]}").json()
    assert (detail["desk"], detail["goal"], detail["priority"]) == (1, 0, 1)
    assert [e["status"] for e in detail["events"]] == ["queued"]


def test_bad_items_are_named_by_index_and_field_and_nothing_is_stored(client, make_fleet, row_counts):
    fleet = _stopped_fleet(client, make_fleet)
    client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}, headers={"Idempotency-Key": "used"})
    before = row_counts()
    items = _items(fleet["id"], 6)
    items[1]["desk"] = 99
    items[3]["fleet_id"] = 123456
    items[4]["goal"] = 7
    items[5]["idempotency_key"] = "used"  # stored before with another body (desk 1, goal 0)
    r = client.post("/tasks/batch", json={"tasks": items})
    assert r.status_code == 422, r.text
    body = r.json()
    assert [(e["index"], e["field"], e["status"]) for e in body["errors"]] == [
        (1, "tasks.1.desk", 422), (3, "tasks.3.fleet_id", 404), (4, "tasks.4.goal", 422), (5, "tasks.5.idempotency_key", 409)]
    assert body["field"] == "tasks.1.desk"
    assert "desk 99 does not exist" in body["detail"] and "4 items are bad" in body["detail"]
    assert row_counts() == before


def test_malformed_items_are_refused_with_their_index_and_nothing_is_stored(client, make_fleet, row_counts):
    fleet = _stopped_fleet(client, make_fleet)
    before = row_counts()
    items = _items(fleet["id"], 3)
    items[2]["desk"] = "zero"
    r = client.post("/tasks/batch", json={"tasks": items})
    assert r.status_code == 422
    assert r.json()["field"] == "tasks.2.desk"
    for body, field in [({"tasks": []}, "tasks"), ({"tasks": _items(fleet["id"], MAX_BATCH_TASKS + 1)}, "tasks"),
                        ({"tasks": _items(fleet["id"], 1, idempotency_key="")}, "tasks.0.idempotency_key"),
                        ({"tasks": _items(fleet["id"], 1, colour="red")}, None)]:
        r = client.post("/tasks/batch", json=body)
        if field is None:  # an unknown field is ignored, as POST /tasks ignores it
            assert r.status_code == 201, r.text
            before = row_counts()
            continue
        assert r.status_code == 422, (body, r.text)
        assert r.json()["field"] == field
    assert row_counts() == before


def test_a_replayed_batch_answers_the_first_tasks_and_stores_nothing_new(client, make_fleet, row_counts):
    fleet = _stopped_fleet(client, make_fleet)
    items = [{**item, "idempotency_key": f"order-{i}"} for i, item in enumerate(_items(fleet["id"], 5))]
    first = client.post("/tasks/batch", json={"tasks": items})
    assert first.status_code == 201
    before = row_counts()
    again = client.post("/tasks/batch", json={"tasks": items})
    assert again.status_code == 200, again.text
    assert [t["id"] for t in again.json()["tasks"]] == [t["id"] for t in first.json()["tasks"]]
    assert not any(t["created"] for t in again.json()["tasks"])
    assert row_counts() == before
    # Partly new: the replays answer their tasks, the new items are stored.
    mixed = client.post("/tasks/batch", json={"tasks": [items[0], {**items[1], "idempotency_key": "order-new"}]})
    assert mixed.status_code == 201
    assert [t["created"] for t in mixed.json()["tasks"]] == [False, True]
    assert mixed.json()["tasks"][0]["id"] == first.json()["tasks"][0]["id"]
    # The single POST's header names the same keys.
    single = client.post("/tasks", json={k: v for k, v in items[2].items() if k != "idempotency_key"}, headers={"Idempotency-Key": "order-2"})
    assert single.status_code == 200 and single.json()["id"] == first.json()["tasks"][2]["id"]


def test_a_key_repeated_within_a_batch(client, make_fleet, row_counts):
    fleet = _stopped_fleet(client, make_fleet)
    same = {"fleet_id": fleet["id"], "desk": 0, "goal": 1, "idempotency_key": "twice"}
    r = client.post("/tasks/batch", json={"tasks": [same, same]})
    assert r.status_code == 201
    a, b = r.json()["tasks"]
    assert a["id"] == b["id"] and (a["created"], b["created"]) == (True, False)
    before = row_counts()
    r = client.post("/tasks/batch", json={"tasks": [{**same, "idempotency_key": "k2"}, {**same, "goal": 0, "idempotency_key": "k2"}]})
    assert r.status_code == 422
    assert [(e["index"], e["field"], e["status"]) for e in r.json()["errors"]] == [(1, "tasks.1.idempotency_key", 409)]
    assert row_counts() == before


def test_concurrent_replays_of_one_batch_create_each_task_once(client, make_fleet):
    fleet = _stopped_fleet(client, make_fleet)
    items = [{**item, "idempotency_key": f"race-{i}"} for i, item in enumerate(_items(fleet["id"], 20))]
    with ThreadPoolExecutor(4) as pool:
        answers = list(pool.map(lambda _: client.post("/tasks/batch", json={"tasks": items}), range(4)))
    assert all(a.status_code in (200, 201) for a in answers), [a.text for a in answers]
    ids = {tuple(t["id"] for t in a.json()["tasks"]) for a in answers}
    assert len(ids) == 1
    assert sum(t["created"] for a in answers for t in a.json()["tasks"]) == 20


def test_a_batch_dispatches_on_a_running_fleet(client, make_fleet, wait_until):
    fleet = make_fleet(robots=2, humans=0)
    r = client.post("/tasks/batch", json={"tasks": _items(fleet["id"], 3)})
    assert r.status_code == 201
    ids = [t["id"] for t in r.json()["tasks"]]
    wait_until(lambda: all(client.get(f"/tasks/{i}").json()["status"] == "completed" for i in ids), timeout=60)


def test_the_clients_submit_tasks(client, make_fleet):
    fleet = _stopped_fleet(client, make_fleet)
    api = Client("http://testserver")
    api._http = client  # the app in-process: TestClient is an httpx.Client
    tasks = api.submit_tasks([{"fleet_id": fleet["id"], "desk": 0, "goal": 1, "idempotency_key": "c-1"},
                              {"fleet_id": fleet["id"], "desk": 1, "goal": 0, "priority": 5}])
    assert [(t.desk, t.goal, t.priority, t.created) for t in tasks] == [(0, 1, 0, True), (1, 0, 5, True)]
    again = api.submit_tasks([{"fleet_id": fleet["id"], "desk": 0, "goal": 1, "idempotency_key": "c-1"}])
    assert again[0].id == tasks[0].id and not again[0].created
    with pytest.raises(ApiError) as err:
        api.submit_tasks([{"fleet_id": fleet["id"], "desk": 0, "goal": 1}, {"fleet_id": fleet["id"], "desk": 9, "goal": 1}])
    assert err.value.status_code == 422 and err.value.field == "tasks.1.desk"
    assert err.value.body["errors"][0]["index"] == 1


def test_the_async_clients_submit_tasks(client, make_fleet):
    fleet = _stopped_fleet(client, make_fleet)

    async def submit() -> list[SubmittedTask]:
        api = AsyncClient("http://testserver")
        api._http = httpx.AsyncClient(transport=httpx.ASGITransport(app=client.app), base_url="http://testserver")
        try:
            return await api.submit_tasks([{"fleet_id": fleet["id"], "desk": 1, "goal": 1, "idempotency_key": "a-1"}])
        finally:
            await api.close()

    tasks = asyncio.run(submit())
    assert tasks[0].created and tasks[0].status == "queued"
    assert client.get(f"/tasks/{tasks[0].id}").json()["goal"] == 1


def test_only_post_reaches_the_batch(client):
    for method in ("GET", "PUT", "DELETE"):
        r = client.request(method, "/tasks/batch")
        assert r.status_code == 405, (method, r.text)
        assert r.headers["Allow"] == "POST"


def test_the_batch_answer_is_the_json_pydantic_writes_for_it():
    """The route's fast answer (plain values, orjson) is the text of TaskBatchOut, for new tasks and replays alike."""
    from datetime import UTC, datetime

    from api.schemas import TaskBatchOut, TaskCreate, TaskOut
    from api.services.tasks import _hash_of, _request_hash, batch_answer_json

    now = datetime(2026, 12, 23, 21, 0, 0, 123456, tzinfo=UTC)
    new = TaskOut.model_construct(id=7, fleet_id=1, desk=3, goal=2, priority=-4, status="queued", robot_id=None, robot_index=None,
                                  attempts=0, max_attempts=3, error=None, created_at=now, updated_at=now, finished_at=None)
    done = TaskOut.model_validate({"id": 5, "fleet_id": 1, "desk": 0, "goal": 1, "priority": 0, "status": "completed", "robot_id": 9,
                                   "robot_index": 2, "attempts": 1, "max_attempts": 3, "error": None, "created_at": now,
                                   "updated_at": datetime(2026, 12, 23, 21, 0, 5, tzinfo=UTC), "finished_at": now,
                                   "route_length": 12.0, "route_turns": 2.5, "route_human_min": 1.4142135623730951})
    stored = [(new, True), (done, False), (new, False)]
    expected = TaskBatchOut.model_validate({"tasks": [{**t.__dict__, "created": c} for t, c in stored]}).model_dump_json()
    assert batch_answer_json(stored).decode() == expected
    for body in (TaskCreate(fleet_id=1, desk=0, goal=1), TaskCreate(fleet_id=12, desk=40, goal=7, priority=-1_000_000)):
        assert _hash_of(body) == _request_hash(body)
