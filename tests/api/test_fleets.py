"""POST/GET /fleets and WS /fleets/{id}/stream."""

from warehouse.layout import default_layout


def test_fleet_starts_on_the_layout_and_ticks(client, make_fleet, wait_until):
    fleet = make_fleet(robots=3, humans=2)
    lay = default_layout()
    assert fleet["n_robots"] == 3 and fleet["n_humans"] == 2 and fleet["tick_rate_hz"] == 0
    assert [tuple(r["cell"]) for r in fleet["robots"]] == list(lay.robot_starts)
    assert [r["status"] for r in fleet["robots"]] == ["idle"] * 3
    assert [r["home_desk"] for r in fleet["robots"]] == [0, 1, 2]
    assert len(fleet["humans"]) == 2
    wait_until(lambda: client.get(f"/fleets/{fleet['id']}").json()["tick"] > 3)
    detail = client.get(f"/fleets/{fleet['id']}").json()
    assert detail["collisions"] == 0 and detail["totals"]["collisions"] == 0
    assert detail["totals"]["tasks"]["queued"] == 0
    for h in detail["humans"]:
        assert tuple(h) not in lay.shelves and tuple(h) not in lay.desks
    assert [f["id"] for f in client.get("/fleets").json()] == [fleet["id"]]


def test_bad_fleet_requests_name_the_field_and_write_nothing(client, policy_bytes, small_layout_text, row_counts):
    policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
    other = client.post("/layouts", json={"text": small_layout_text}).json()["id"]
    before = row_counts()
    cases = [
        ({"policy_id": 999}, 404, "policy_id"),
        ({"policy_id": policy_id, "layout_id": other}, 422, "layout_id"),
        ({"policy_id": policy_id, "layout_id": 999}, 404, "layout_id"),
        ({"policy_id": policy_id, "robots": 4}, 422, "robots"),
        ({"policy_id": policy_id, "robots": 0}, 422, "robots"),
        ({"policy_id": policy_id, "humans": 3}, 422, "humans"),
        ({"policy_id": policy_id, "tick_rate_hz": -1}, 422, "tick_rate_hz"),
        ({"robots": 2}, 422, "policy_id"),
    ]
    for body, code, field in cases:
        r = client.post("/fleets", json=body)
        assert r.status_code == code, (body, r.text)
        assert r.json()["field"] == field, (body, r.json())
    assert row_counts() == before
    assert client.get("/fleets/123").status_code == 404


def test_stream_pushes_snapshot_then_every_tick(client, make_fleet):
    fleet = make_fleet(robots=2, humans=1)
    task = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).json()
    seen_status = set()
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream") as ws:
        first = ws.receive_json()
        assert first["type"] == "snapshot" and first["fleet"]["id"] == fleet["id"]
        ticks = []
        for _ in range(40):
            msg = ws.receive_json()
            assert msg["type"] == "tick"
            assert len(msg["robots"]) == 2 and len(msg["humans"]) == 1
            assert msg["collisions"] == 0
            ticks.append(msg["tick"])
            seen_status |= {c["status"] for c in msg["tasks"] if c["task_id"] == task["id"]}
        assert ticks == sorted(ticks) and len(set(ticks)) == len(ticks)
        assert ticks[-1] - ticks[0] >= 39
    assert seen_status or client.get(f"/tasks/{task['id']}").json()["status"] != "queued"


def test_stream_of_unknown_fleet_says_so(client):
    with client.websocket_connect("/fleets/77/stream") as ws:
        msg = ws.receive_json()
        assert msg["type"] == "error" and msg["field"] == "fleet_id"


def test_a_fleet_run_by_another_process_is_followed_through_the_database(client, make_fleet, settings, wait_until):
    from datetime import UTC, datetime, timedelta

    from sqlalchemy import update

    from api.models import FleetRow
    from api.services.fleet_runtime import FleetRuntime, PolicyCache

    fleet = make_fleet(robots=2, humans=1)
    state = client.app.state.warehouse
    # Another process takes the fleet over: ours notices the lost lease and stops ticking it.
    with state.db.transaction() as s:
        s.execute(update(FleetRow).where(FleetRow.id == fleet["id"]).values(owner="other-process", lease_until=datetime.now(UTC) + timedelta(hours=1)))
    wait_until(lambda: state.fleets.get(fleet["id"]) is None)
    other = FleetRuntime(state.db, fleet["id"], settings, "other-process", PolicyCache())
    sim = other._load()
    task = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 1, "goal": 0}).json()
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream") as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot"
        other._tick_once(sim)
        msg = ws.receive_json()
        assert msg["type"] == "tick" and msg["tick"] == snap["fleet"]["tick"] + 1
        assert [c["status"] for c in msg["tasks"] if c["task_id"] == task["id"]] == ["assigned"]
    assert client.get(f"/tasks/{task['id']}").json()["status"] == "assigned"
