"""POST /fleets with explicit priorities: recorded on the fleet, passed to its planner, the fleet's MinDist for
its route metrics; bad weights refused with a 422 naming the field, nothing written."""

import pytest

from warehouse.layout import default_layout

PRIORITIES = {"length": 0.5, "safety": 0.5, "energy": 0.5, "min_dist": 2.5, "obstacles": 6, "human_weight": 10.0}


def _layout_id(client) -> int:
    r = client.post("/layouts", json={"text": default_layout().text})
    assert r.status_code in (200, 201), r.text
    return int(r.json()["id"])


@pytest.mark.parametrize("planner", ["pibt", "gpibt", "baseline"])
def test_a_fleets_priorities_are_recorded_reach_its_planner_and_set_its_min_dist(client, wait_until, planner):
    r = client.post("/fleets", json={"planner": planner, "layout_id": _layout_id(client), "robots": 3, "humans": 2,
                                     "tick_rate_hz": 0, "priorities": PRIORITIES})
    assert r.status_code == 201, r.text
    fleet = r.json()
    assert fleet["priorities"] == PRIORITIES
    detail = wait_until(lambda: (d := client.get(f"/fleets/{fleet['id']}").json())["tick"] >= 10 and d, timeout=60)
    assert detail["priorities"] == PRIORITIES and detail["collisions"] == 0
    assert detail["route"]["min_dist"] == 2.5
    runtime = client.app.state.warehouse.fleets.get(fleet["id"])
    assert runtime is not None and runtime.sim is not None
    config = runtime.sim.planner_object.config
    assert config.priorities.as_dict() == PRIORITIES
    assert [f["priorities"] for f in client.get("/fleets").json()] == [PRIORITIES]


@pytest.mark.parametrize(("field", "value"), [("human_reach", 6.0), ("human_detour", 1.25)])
def test_a_fleets_routing_field_is_recorded_and_reaches_its_planner(client, wait_until, field, value):
    given = {**PRIORITIES, field: value}
    r = client.post("/fleets", json={"planner": "pibt", "layout_id": _layout_id(client), "robots": 3, "humans": 2,
                                     "tick_rate_hz": 0, "priorities": given})
    assert r.status_code == 201, r.text
    assert r.json()["priorities"] == given
    wait_until(lambda: client.get(f"/fleets/{r.json()['id']}").json()["tick"] >= 5, timeout=60)
    runtime = client.app.state.warehouse.fleets.get(r.json()["id"])
    assert runtime is not None and runtime.sim is not None
    planner = runtime.sim.planner_object
    assert getattr(planner.config.priorities, field) == value
    if field == "human_reach":
        assert planner.config.priorities.reach == value and planner.detour is None
    else:
        assert planner.detour is not None and planner.detour.budget == value


def test_a_fleet_without_priorities_records_none_and_keeps_min_dist_3(client, wait_until):
    r = client.post("/fleets", json={"planner": "pibt", "layout_id": _layout_id(client), "robots": 2, "humans": 1,
                                     "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    assert r.json()["priorities"] is None
    detail = wait_until(lambda: (d := client.get(f"/fleets/{r.json()['id']}").json())["tick"] >= 5 and d, timeout=60)
    assert detail["route"]["min_dist"] == 3.0


@pytest.mark.parametrize(
    ("priorities", "field"),
    [
        ({"length": -1}, "priorities.length"),
        ({"energy": "NaN"}, "priorities.energy"),
        ({"length": 1, "human_weight": -1}, "priorities.human_weight"),
        ({"length": 1, "min_dist": 0}, "priorities.min_dist"),
        ({"length": 1, "obstacles": 0}, "priorities.obstacles"),
        ({"length": 1, "human_reach": 2}, "priorities.human_reach"),
        ({"length": 1, "min_dist": 4, "human_reach": 3.5}, "priorities.human_reach"),
        ({"length": 1, "human_detour": 0.5}, "priorities.human_detour"),
        ({"length": 1, "human_detour": "NaN"}, "priorities.human_detour"),
        ({"length": 1, "speed": 2}, "priorities.speed"),
        ({"length": 0, "safety": 0, "energy": 0}, "priorities"),
    ],
)
def test_bad_fleet_priorities_are_refused_naming_the_field(client, row_counts, priorities, field):
    layout_id = _layout_id(client)
    before = row_counts()
    r = client.post("/fleets", json={"planner": "pibt", "layout_id": layout_id, "robots": 2, "humans": 1,
                                     "priorities": priorities})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field, r.json()
    assert row_counts() == before
