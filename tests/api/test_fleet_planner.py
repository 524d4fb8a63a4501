"""Fleets choose their planner: PIBT on the policy's Q-tables ("qtable"), plain PIBT ("pibt"), space-time A* ("baseline"),
guided PIBT ("gpibt") or windowed guided PIBT with LNS repair ("wppl")."""

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from warehouse.layout import default_layout

LIFECYCLE = ["queued", "assigned", "picking", "delivering", "returning", "completed"]


def _layout_id(client) -> int:
    r = client.post("/layouts", json={"text": default_layout().text})
    assert r.status_code in (200, 201), r.text
    return int(r.json()["id"])


def _all_done(client, task_ids):
    tasks = [client.get(f"/tasks/{t}").json() for t in task_ids]
    return tasks if all(t["status"] in ("completed", "cancelled", "failed") for t in tasks) else None


@pytest.mark.parametrize("planner", ["baseline", "pibt", "gpibt", "wppl"])
def test_fleet_without_a_policy_completes_deliveries_without_collisions(client, wait_until, planner):
    layout_id = _layout_id(client)
    r = client.post("/fleets", json={"planner": planner, "layout_id": layout_id, "robots": 3, "humans": 2, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    fleet = r.json()
    assert fleet["planner"] == planner and fleet["policy_id"] is None and fleet["layout_id"] == layout_id
    assert [tuple(rb["cell"]) for rb in fleet["robots"]] == list(default_layout().robot_starts)
    task_ids = []
    for i in range(10):
        t = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": i % 3, "goal": (2 * i + 1) % 3, "priority": i % 2})
        assert t.status_code == 201, t.text
        task_ids.append(t.json()["id"])
    done = wait_until(lambda: _all_done(client, task_ids), timeout=120)
    for t in done:
        assert t["status"] == "completed", t
        assert [e["status"] for e in t["events"]] == LIFECYCLE
    detail = client.get(f"/fleets/{fleet['id']}").json()
    assert detail["planner"] == planner and detail["policy_id"] is None
    assert detail["collisions"] == 0 and detail["totals"]["collisions"] == 0
    assert all(rb["collisions"] == 0 for rb in detail["robots"])
    assert detail["totals"]["deliveries"] == 10 and detail["totals"]["tasks"]["completed"] == 10
    assert [(f["id"], f["planner"], f["policy_id"]) for f in client.get("/fleets").json()] == [(fleet["id"], planner, None)]


def test_planner_defaults_to_qtable_and_baseline_may_take_a_policy(client, make_fleet, policy_bytes):
    qtable = make_fleet(robots=1, humans=0)
    assert qtable["planner"] == "qtable" and qtable["policy_id"] is not None
    policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
    r = client.post("/fleets", json={"planner": "baseline", "policy_id": policy_id, "robots": 2, "humans": 1, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    assert r.json()["planner"] == "baseline" and r.json()["policy_id"] == policy_id
    assert r.json()["layout_id"] == client.get(f"/policies/{policy_id}").json()["layout_id"]


def test_bad_planner_requests_name_the_field_and_write_nothing(client, policy_bytes, small_layout_text, row_counts):
    policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
    layout_id = client.get(f"/policies/{policy_id}").json()["layout_id"]
    small = client.post("/layouts", json={"text": small_layout_text}).json()["id"]
    before = row_counts()
    cases = [
        ({"planner": "baseline"}, 422, "layout_id", "planner 'baseline'"),
        ({"planner": "baseline", "policy_id": None, "layout_id": None}, 422, "layout_id", "planner 'baseline'"),
        ({"planner": "baseline", "layout_id": 999}, 404, "layout_id", "999"),
        ({"planner": "baseline", "policy_id": 999, "layout_id": layout_id}, 404, "policy_id", "999"),
        ({"planner": "baseline", "policy_id": policy_id, "layout_id": small}, 422, "layout_id", "trained on layout"),
        ({"planner": "baseline", "layout_id": small, "robots": 3}, 422, "robots", "robot start cells"),
        ({"planner": "baseline", "layout_id": small, "robots": 2, "humans": 3}, 422, "humans", "human start cells"),
        ({"planner": "pibt"}, 422, "layout_id", "planner 'pibt'"),
        ({"planner": "pibt", "layout_id": 999}, 404, "layout_id", "999"),
        ({"planner": "pibt", "policy_id": policy_id, "layout_id": small}, 422, "layout_id", "trained on layout"),
        ({"planner": "pibt", "layout_id": small, "robots": 3}, 422, "robots", "robot start cells"),
        ({"planner": "PIBT", "layout_id": layout_id}, 422, "planner", "pibt"),
        ({"planner": "qtable", "layout_id": layout_id}, 422, "policy_id", "planner 'qtable'"),
        ({"layout_id": layout_id}, 422, "policy_id", "planner 'qtable'"),
        ({"planner": "astar", "layout_id": layout_id}, 422, "planner", "qtable"),
        ({"planner": None, "policy_id": policy_id}, 422, "planner", "qtable"),
    ]
    for body, code, field, words in cases:
        r = client.post("/fleets", json=body)
        assert r.status_code == code, (body, r.text)
        assert r.json()["field"] == field, (body, r.json())
        assert r.json()["detail"].startswith(f"{field}: ") and words in r.json()["detail"], (body, r.json())
    assert row_counts() == before


def test_restart_rebuilds_each_fleet_with_its_planner_and_policy(settings, policy_bytes, wait_until):
    with TestClient(create_app(settings)) as client:
        layout_id = _layout_id(client)
        policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
        bodies = {
            "baseline, no policy": {"planner": "baseline", "layout_id": layout_id},
            "baseline, policy": {"planner": "baseline", "policy_id": policy_id},
            "qtable": {"policy_id": policy_id},
            "pibt, no policy": {"planner": "pibt", "layout_id": layout_id},
        }
        ids = {}
        for name, body in bodies.items():
            r = client.post("/fleets", json={**body, "robots": 2, "humans": 1, "tick_rate_hz": 0})
            assert r.status_code == 201, r.text
            ids[name] = r.json()["id"]
        task = client.post("/tasks", json={"fleet_id": ids["baseline, no policy"], "desk": 2, "goal": 1}).json()
        wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] in ("picking", "delivering", "returning", "completed"))
        ticks = {name: client.get(f"/fleets/{fid}").json()["tick"] for name, fid in ids.items()}
    # A new process on the same database takes the fleets back (the first released its leases at shutdown).
    with TestClient(create_app(settings)) as client:
        state = client.app.state.warehouse
        expected = {"baseline, no policy": ("baseline", False), "baseline, policy": ("baseline", True), "qtable": ("qtable", True),
                    "pibt, no policy": ("pibt", False)}
        for name, (planner, has_policy) in expected.items():
            runtime = wait_until(lambda fid=ids[name]: state.fleets.get(fid))
            assert runtime.ready.wait(10) and runtime.error is None, runtime.error
            assert runtime.sim is not None
            assert runtime.sim.planner == planner and (runtime.sim.policy is not None) == has_policy, name
            detail = wait_until(lambda fid=ids[name], t=ticks[name]: (d := client.get(f"/fleets/{fid}").json())["tick"] > t and d)
            assert detail["planner"] == planner and (detail["policy_id"] == policy_id) == has_policy
            assert detail["status"] == "running" and detail["error"] is None
        done = wait_until(lambda: _all_done(client, [task["id"]]), timeout=60)
        assert done[0]["status"] == "completed"
        assert client.get(f"/fleets/{ids['baseline, no policy']}").json()["collisions"] == 0


def test_openapi_describes_the_planner(client):
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    create = schemas["FleetCreate"]
    assert create["properties"]["planner"]["enum"] == ["qtable", "pibt", "baseline", "gpibt", "wppl"]
    assert create["properties"]["planner"]["default"] == "qtable"
    assert "policy_id" not in create.get("required", [])
    assert {"type": "null"} in create["properties"]["policy_id"]["anyOf"]
    # Either a policy, or a planner that needs none with a layout.
    assert [sorted(alt["required"]) for alt in create["anyOf"]] == [["policy_id"], ["layout_id", "planner"]]
    assert create["anyOf"][1]["properties"]["planner"]["enum"] == ["pibt", "baseline", "gpibt", "wppl"]
    assert "'pibt', 'baseline', 'gpibt' and 'wppl' need no policy" in create["properties"]["planner"]["description"]
    for out in ("FleetOut", "FleetDetail"):
        props = schemas[out]["properties"]
        assert props["planner"]["enum"] == ["qtable", "pibt", "baseline", "gpibt", "wppl"]
        assert {"type": "null"} in props["policy_id"]["anyOf"]
        assert {"planner", "policy_id"} <= set(schemas[out]["required"])


def test_a_pibt_fleet_may_take_a_policy_and_a_qtable_fleet_moves_by_pibt(client, make_fleet, policy_bytes, wait_until):
    policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
    r = client.post("/fleets", json={"planner": "pibt", "policy_id": policy_id, "robots": 2, "humans": 1, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    assert r.json()["planner"] == "pibt" and r.json()["policy_id"] == policy_id
    qtable = make_fleet(robots=3, humans=2)
    task_ids = [client.post("/tasks", json={"fleet_id": fid, "desk": i % 3, "goal": (i + 1) % 3}).json()["id"]
                for fid in (r.json()["id"], qtable["id"]) for i in range(4)]
    done = wait_until(lambda: _all_done(client, task_ids), timeout=120)
    assert [t["status"] for t in done] == ["completed"] * 8
    for fid in (r.json()["id"], qtable["id"]):
        detail = client.get(f"/fleets/{fid}").json()
        assert detail["collisions"] == 0 and detail["totals"]["deliveries"] == 4
