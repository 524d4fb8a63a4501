"""POST/GET /tasks: validation, idempotency, completion with history, filters, cursor pagination, cancel."""

from datetime import UTC, datetime, timedelta

ORDER = ["queued", "assigned", "picking", "delivering", "returning", "completed"]


def _done(client, ids):
    tasks = [client.get(f"/tasks/{i}").json() for i in ids]
    return tasks if all(t["status"] in ("completed", "cancelled", "failed") for t in tasks) else None


def test_ten_deliveries_complete_with_their_history(client, make_fleet, wait_until):
    fleet = make_fleet(robots=3, humans=2)
    ids = []
    for i in range(10):
        r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": i % 3, "goal": (i * 2) % 3, "priority": i % 2})
        assert r.status_code == 201, r.text
        assert r.json()["status"] in ("queued", "assigned")
        ids.append(r.json()["id"])
    tasks = wait_until(lambda: _done(client, ids), timeout=60)
    for t in tasks:
        assert t["status"] == "completed", t
        statuses = [e["status"] for e in t["events"]]
        assert statuses == ORDER, statuses
        ticks = [e["tick"] for e in t["events"]]
        assert ticks == sorted(ticks)
        assert t["robot_index"] in (0, 1, 2) and t["attempts"] == 1 and t["finished_at"] is not None
        assert all(e["robot_index"] == t["robot_index"] for e in t["events"][1:])
    detail = client.get(f"/fleets/{fleet['id']}").json()
    assert detail["collisions"] == 0
    assert detail["totals"]["deliveries"] == 10 and detail["totals"]["tasks"]["completed"] == 10
    assert all(r["collisions"] == 0 for r in detail["robots"])


def test_bad_task_requests_name_the_field_and_write_nothing(client, make_fleet, row_counts):
    fleet = make_fleet(robots=1, humans=0)
    before = row_counts()
    cases = [
        ({"fleet_id": 999, "desk": 0, "goal": 0}, 404, "fleet_id"),
        ({"fleet_id": fleet["id"], "desk": 3, "goal": 0}, 422, "desk"),
        ({"fleet_id": fleet["id"], "desk": 0, "goal": 7}, 422, "goal"),
        ({"fleet_id": fleet["id"], "desk": -1, "goal": 0}, 422, "desk"),
        ({"fleet_id": fleet["id"], "desk": 0}, 422, "goal"),
        ({"fleet_id": fleet["id"], "desk": "x", "goal": 0}, 422, "desk"),
    ]
    for body, code, field in cases:
        r = client.post("/tasks", json=body)
        assert r.status_code == code, (body, r.text)
        assert r.json()["field"] == field, (body, r.json())
        assert field in r.json()["detail"]
    assert "numbered 0 to 2" in client.post("/tasks", json=cases[1][0]).json()["detail"]
    assert row_counts() == before
    assert client.get("/tasks/999").status_code == 404
    assert client.post("/tasks/999/cancel").status_code == 404


def test_idempotency_key(client, make_fleet, row_counts):
    fleet = make_fleet(robots=1, humans=0, tick_rate_hz=0.5)
    body = {"fleet_id": fleet["id"], "desk": 0, "goal": 1}
    first = client.post("/tasks", json=body, headers={"Idempotency-Key": "order-1"})
    assert first.status_code == 201
    counts = row_counts()
    second = client.post("/tasks", json=body, headers={"Idempotency-Key": "order-1"})
    assert second.status_code == 200 and second.json()["id"] == first.json()["id"]
    other = client.post("/tasks", json={**body, "goal": 2}, headers={"Idempotency-Key": "order-1"})
    assert other.status_code == 409 and other.json()["field"] == "Idempotency-Key"
    # The live fleet may dispatch the task meanwhile (its own events); the repeated requests wrote nothing.
    after = row_counts()
    assert {k: v for k, v in after.items() if k != "task_events"} == {k: v for k, v in counts.items() if k != "task_events"}
    history = client.get(f"/tasks/{first.json()['id']}").json()["events"]
    assert [e["status"] for e in history].count("queued") == 1
    third = client.post("/tasks", json=body, headers={"Idempotency-Key": "order-2"})
    assert third.status_code == 201 and third.json()["id"] != first.json()["id"]


def test_filters_and_cursor_pagination(client, make_fleet, wait_until):
    slow = make_fleet(robots=1, humans=0, tick_rate_hz=1)
    start = datetime.now(UTC) - timedelta(seconds=1)
    ids = [client.post("/tasks", json={"fleet_id": slow["id"], "desk": 0, "goal": i % 3}).json()["id"] for i in range(7)]
    seen, cursor, pages = [], None, 0
    while True:
        params = {"limit": 3, "fleet_id": slow["id"]}
        if cursor:
            params["cursor"] = cursor
        page = client.get("/tasks", params=params).json()
        seen += [t["id"] for t in page["items"]]
        pages += 1
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert seen == ids and pages == 3
    queued = client.get("/tasks", params={"status": "queued", "fleet_id": slow["id"], "limit": 100}).json()["items"]
    assert all(t["status"] == "queued" for t in queued) and len(queued) >= 5
    both = client.get("/tasks", params=[("status", "queued"), ("status", "assigned,picking"), ("limit", 100)]).json()["items"]
    assert len(both) >= len(queued)
    future = (datetime.now(UTC) + timedelta(hours=1)).isoformat()
    assert client.get("/tasks", params={"created_after": future}).json()["items"] == []
    in_range = client.get("/tasks", params={"created_after": start.isoformat(), "created_before": future, "limit": 100}).json()["items"]
    assert [t["id"] for t in in_range] == ids
    robot_id = slow["robots"][0]["id"]
    wait_until(lambda: client.get("/tasks", params={"robot_id": robot_id}).json()["items"])
    mine = client.get("/tasks", params={"robot_id": robot_id}).json()["items"]
    assert all(t["robot_id"] == robot_id for t in mine)
    assert client.get("/tasks", params={"cursor": "garbage!"}).json()["field"] == "cursor"
    assert client.get("/tasks", params={"status": "lost"}).json()["field"] == "status"
    assert client.get("/tasks", params={"limit": 0}).json()["field"] == "limit"
    assert client.get("/tasks", params={"created_after": "2024-01-01T00:00:00"}).status_code == 422


def test_cancel_queued_and_in_flight_tasks(client, make_fleet, wait_until):
    fleet = make_fleet(robots=1, humans=0, tick_rate_hz=20)
    a = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 2}).json()
    b = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).json()
    wait_until(lambda: client.get(f"/tasks/{a['id']}").json()["status"] in ("picking", "delivering"))
    assert client.get(f"/tasks/{b['id']}").json()["status"] == "queued"
    cb = client.post(f"/tasks/{b['id']}/cancel")
    assert cb.status_code == 200 and cb.json()["status"] == "cancelled"
    ca = client.post(f"/tasks/{a['id']}/cancel")
    assert ca.status_code == 200 and ca.json()["status"] == "cancelled"
    assert client.post(f"/tasks/{a['id']}/cancel").status_code == 200  # cancelling twice is harmless
    robot = wait_until(lambda: (r := client.get(f"/fleets/{fleet['id']}").json()["robots"][0])["status"] == "idle" and r)
    assert robot["task_id"] is None
    history = [e["status"] for e in client.get(f"/tasks/{a['id']}").json()["events"]]
    assert history[-1] == "cancelled" and history.count("cancelled") == 1
    # The robot is free again: a new task is done; a finished task cannot be cancelled.
    c = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 0}).json()
    c_done = wait_until(lambda: (t := client.get(f"/tasks/{c['id']}").json())["status"] == "completed" and t, timeout=60)
    assert c_done["robot_index"] == 0
    late = client.post(f"/tasks/{c['id']}/cancel")
    assert late.status_code == 409 and late.json()["field"] == "status"
