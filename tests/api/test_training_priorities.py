"""Priorities end to end: POST /training-runs with weights -> the policy's metadata -> a served fleet on it;
bad weights refused with a 422 naming the field, nothing written."""

import pytest

PRIORITIES = {"length": 0.5, "safety": 0.5, "energy": 1.0, "min_dist": 2.5, "obstacles": 6, "human_weight": 4.0}


def test_priorities_flow_from_a_training_run_to_a_running_fleet(client, wait_until):
    r = client.post("/training-runs", json={"strategy": "tl-cl", "episodes": [5, 5, 5, 5], "seed": 1,
                                            "priorities": PRIORITIES})
    assert r.status_code == 202, r.text
    run = r.json()
    assert run["priorities"] == PRIORITIES
    done = wait_until(lambda: (x := client.get(f"/training-runs/{run['id']}").json())["status"] not in ("queued", "running") and x, timeout=120)
    assert done["status"] == "succeeded", done
    policy = client.get(f"/policies/{done['policy_id']}").json()
    assert policy["metadata"]["priorities"] == PRIORITIES
    r = client.post("/fleets", json={"policy_id": policy["id"], "robots": 3, "humans": 2, "tick_rate_hz": 0})
    assert r.status_code == 201, r.text
    fleet = r.json()
    moved = wait_until(lambda: (d := client.get(f"/fleets/{fleet['id']}").json())["tick"] >= 20 and d, timeout=60)
    assert moved["tick"] >= 20


def test_a_run_without_priorities_records_none(client):
    r = client.post("/training-runs", json={"strategy": "rl", "episodes": [1]})
    assert r.status_code == 202, r.text
    assert r.json()["priorities"] is None


@pytest.mark.parametrize(
    ("priorities", "field"),
    [
        ({"length": -1}, "priorities.length"),
        ({"length": 1, "safety": -0.5}, "priorities.safety"),
        ({"energy": "NaN"}, "priorities.energy"),
        ({"length": 1, "human_weight": -1}, "priorities.human_weight"),
        ({"length": 1, "min_dist": 0}, "priorities.min_dist"),
        ({"length": 1, "min_dist": -2}, "priorities.min_dist"),
        ({"length": 1, "obstacles": 0}, "priorities.obstacles"),
        ({"length": 1, "human_reach": 2}, "priorities.human_reach"),
        ({"length": 1, "min_dist": 4, "human_reach": 3.5}, "priorities.human_reach"),
        ({"length": 1, "human_detour": 0.99}, "priorities.human_detour"),
        ({"length": 1, "human_detour": True}, "priorities.human_detour"),
        ({"length": 1, "speed": 2}, "priorities.speed"),
        ({"length": True}, "priorities.length"),
        ({}, "priorities"),
        ({"length": 0, "safety": 0, "energy": 0}, "priorities"),
    ],
)
def test_bad_priorities_are_refused_naming_the_field(client, row_counts, priorities, field):
    before = row_counts()
    r = client.post("/training-runs", json={"strategy": "rl", "episodes": [1], "priorities": priorities})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field, r.json()
    assert row_counts() == before


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity"])
def test_non_finite_weights_in_the_json_text_are_refused(client, row_counts, literal):
    before = row_counts()
    body = b'{"strategy": "rl", "episodes": [1], "priorities": {"length": 1, "safety": ' + literal + b"}}"
    r = client.post("/training-runs", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "priorities.safety"
    assert row_counts() == before
