"""POST/GET /training-runs: the real trainer in a worker process, progress in the database, cancel."""

import pytest


def test_training_run_stores_a_policy(client, wait_until):
    r = client.post("/training-runs", json={"strategy": "tl-cl", "episodes": [5, 5, 5, 5], "seed": 3})
    assert r.status_code == 202, r.text
    run = r.json()
    assert run["status"] in ("queued", "running")
    done = wait_until(lambda: (x := client.get(f"/training-runs/{run['id']}").json())["status"] not in ("queued", "running") and x, timeout=90)
    assert done["status"] == "succeeded", done
    assert done["policy_id"] is not None and done["stage"] == 4 and done["moving_success"] is not None
    assert done["started_at"] and done["finished_at"]
    policy = client.get(f"/policies/{done['policy_id']}").json()
    assert policy["metadata"]["schedule"] == [5, 5, 5, 5] and policy["metadata"]["seed"] == 3
    assert policy["training_run_id"] == run["id"] and policy["layout_id"] == run["layout_id"]
    assert [x["id"] for x in client.get("/training-runs").json()] == [run["id"]]


def test_cancel_a_running_training_run(client, wait_until):
    run = client.post("/training-runs", json={"strategy": "rl", "episodes": [200000]}).json()
    wait_until(lambda: client.get(f"/training-runs/{run['id']}").json()["episode"] is not None, timeout=90)
    r = client.post(f"/training-runs/{run['id']}/cancel")
    assert r.status_code == 200 and r.json()["cancel_requested"]
    done = wait_until(lambda: (x := client.get(f"/training-runs/{run['id']}").json())["status"] != "running" and x, timeout=60)
    assert done["status"] == "cancelled" and done["policy_id"] is None
    assert client.get("/policies").json() == []
    assert client.post(f"/training-runs/{run['id']}/cancel").json()["status"] == "cancelled"


@pytest.mark.parametrize(
    ("body", "code", "field"),
    [
        ({"strategy": "tl-cl", "episodes": [5, 5]}, 422, "episodes"),
        ({"strategy": "tl-cl", "episodes": [5, 0, 5, 5]}, 422, "episodes"),
        ({"strategy": "fast"}, 422, "strategy"),
        ({"layout_id": 404}, 404, "layout_id"),
        ({"robots": 9, "episodes": [1, 1, 1, 1]}, 422, "robots"),
    ],
)
def test_bad_training_requests(client, row_counts, body, code, field):
    before = row_counts()
    r = client.post("/training-runs", json=body)
    assert r.status_code == code, r.text
    assert r.json()["field"] == field
    assert row_counts() == before
    assert client.get("/training-runs/5").status_code == 404
