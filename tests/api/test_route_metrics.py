"""The served fleet's route metrics: the task record, the fleet's JSON, /metrics and the stream's near_human flag."""

from __future__ import annotations

import math

from prometheus_client.parser import text_string_to_metric_families

from api.services import fleets as fleet_service
from warehouse.layout import default_layout
from warehouse.path_metrics import MIN_DIST

ROUTE_KEYS = {"ticks", "deliveries", "min_dist", "path_length_mean", "turns_per_delivery", "human_distance_mean",
              "human_distance_min", "ticks_near_humans", "obstacle_distance_mean", "robots_near_humans"}


def _fleet(client, robots: int = 2, humans: int = 2) -> int:  # type: ignore[no-untyped-def]
    layout = client.post("/layouts", json={"text": default_layout().text}).json()
    r = client.post("/fleets", json={"planner": "baseline", "layout_id": layout["id"], "robots": robots,
                                     "humans": humans, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _near(cell: list[int], humans: list[list[int]]) -> bool:
    return any(math.dist(cell, h) < MIN_DIST for h in humans)


def test_completed_tasks_record_their_route_and_the_fleet_shows_its_figures(client, wait_until):
    fleet = _fleet(client)
    lay = default_layout()
    jobs = [(0, 1), (1, 2)]
    ids = [client.post("/tasks", json={"fleet_id": fleet, "desk": d, "goal": g}).json()["id"] for d, g in jobs]
    done = [wait_until(lambda i=i: (t := client.get(f"/tasks/{i}").json())["status"] == "completed" and t, timeout=60)
            for i in ids]
    for task, (d, g) in zip(done, jobs, strict=True):
        # desk -> goal -> desk at least, on the four-connected floor: whole cells and whole quarter turns
        shortest = int(lay.distances_to(lay.index(lay.goals[g]))[lay.index(lay.desks[d])])
        assert task["route_length"] >= 2 * shortest and float(task["route_length"]).is_integer()
        assert task["route_turns"] >= 1 and float(task["route_turns"]).is_integer()
        assert task["route_human_min"] >= 1.0  # never on a human's cell
    listed = client.get("/tasks", params={"fleet_id": fleet}).json()["items"]
    assert {t["id"]: t["route_length"] for t in listed} == {t["id"]: t["route_length"] for t in done}
    route = client.get(f"/fleets/{fleet}").json()["route"]
    assert set(route) == ROUTE_KEYS and route["deliveries"] >= 2 and route["min_dist"] == MIN_DIST
    assert route["path_length_mean"] > 0 and route["human_distance_min"] >= 1.0 and route["ticks"] > 0
    queued = client.post("/tasks", json={"fleet_id": fleet, "desk": 0, "goal": 0}).json()
    assert queued["route_length"] is None and queued["route_turns"] is None


def test_metrics_show_the_fleet_gauges_and_the_route_histograms(client, wait_until):
    fleet = _fleet(client)
    task = client.post("/tasks", json={"fleet_id": fleet, "desk": 0, "goal": 2}).json()
    wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] == "completed", timeout=60)
    samples = {}
    for family in text_string_to_metric_families(client.get("/metrics").text):
        for s in family.samples:
            samples[(s.name, s.labels.get("fleet_id"))] = s.value
    label = str(fleet)
    for name in ("warehouse_fleet_path_length_per_delivery", "warehouse_fleet_turns_per_delivery",
                 "warehouse_fleet_human_distance_mean", "warehouse_fleet_human_distance_min",
                 "warehouse_fleet_ticks_near_humans", "warehouse_fleet_obstacle_distance_mean",
                 "warehouse_fleet_robots_near_humans"):
        assert (name, label) in samples, name
    assert samples[("warehouse_fleet_path_length_per_delivery", label)] > 0
    assert samples[("warehouse_task_route_length_cells_count", None)] >= 1
    assert samples[("warehouse_task_route_turns_count", None)] >= 1
    assert samples[("warehouse_task_route_human_distance_min_cells_count", None)] >= 1


def test_every_robot_in_the_stream_says_whether_a_human_is_near(client):
    fleet = _fleet(client, robots=3, humans=2)
    client.post("/tasks", json={"fleet_id": fleet, "desk": 0, "goal": 1})
    with client.websocket_connect(f"/fleets/{fleet}/stream") as ws:
        assert ws.receive_json()["type"] == "snapshot"
        for _ in range(30):
            msg = ws.receive_json()
            for robot in msg["robots"]:
                assert robot["near_human"] is _near(robot["cell"], msg["humans"])
    with client.app.state.warehouse.db.session(read_only=True) as s:  # the message of a fleet another process runs, from the database
        message, _ = fleet_service.stream_message_from_db(s, fleet, 0)
    for robot in message["robots"]:
        assert robot["near_human"] is _near(robot["cell"], message["humans"])
