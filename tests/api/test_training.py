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
    assert r.json()["field"].split(".")[0] == field  # a stage's count is named by its index: episodes.1
    assert row_counts() == before
    assert client.get("/training-runs/5").status_code == 404


def test_a_finished_run_stores_its_final_progress(client, db_url, monkeypatch):
    """The record of a finished run shows where it ended (episode, epsilon), not the last report written mid-run.

    The worker writes progress at most every PROGRESS_SECONDS; with that made longer than the run, only the first
    report is written on the way, so the final record can only be right if the end itself is stored.
    """
    import os
    from datetime import UTC, datetime, timedelta

    from api.db import Database
    from api.models import TrainingRunRow
    from api.services import training
    from curricula.train import train_policy
    from warehouse.layout import default_layout

    episodes = [20, 20, 20, 40]
    db = Database(db_url)
    try:
        with db.transaction() as s:  # a run owned by this test, so the service's supervisor leaves it alone
            layout_id = training.default_layout_row(s).id
            row = TrainingRunRow(layout_id=layout_id, strategy="tl-cl", episodes=episodes, seed=5, status="queued",
                                 owner="this-test", lease_until=datetime.now(UTC) + timedelta(hours=1))
            s.add(row)
            s.flush()
            run_id = row.id
    finally:
        db.dispose()
    monkeypatch.setattr(training, "PROGRESS_SECONDS", 3600.0)
    assert training.run_training(db_url, run_id, "this-test", os.getppid()) == "succeeded"
    done = client.get(f"/training-runs/{run_id}").json()
    # The same run trained again (runs are deterministic): its last progress report is the final state.
    reports = []
    train_policy(default_layout(), "tl-cl", tuple(episodes), seed=5, on_progress=reports.append)
    first, last = reports[0], reports[-1]
    assert first.epsilon != last.epsilon  # otherwise a stale record could not be told apart
    # the tuned lifelong stage (300 episodes for every fleet) is the run's last stage
    assert (last.stage_index, last.stage, last.episode, last.episodes, last.lifelong) == (4, 4, 300, 300, True)
    assert (done["stage_index"], done["stage"], done["episode"], done["stage_episodes"]) == (4, 4, 300, 300)
    assert done["epsilon"] == pytest.approx(last.epsilon)
    assert done["moving_success"] == pytest.approx(last.moving_success)


def test_training_runs_take_the_fleet_defaults_of_warehouse_train(client, wait_until):
    """A layout with nine robots: the service's run shares one table, pays 10 for a wait and ends with the
    lifelong stage, as the CLI's."""
    text = "DDD......\nRRRRRRRRR\n.........\nG.......G\n"
    layout = client.post("/layouts", json={"text": text, "name": "nine"})
    assert layout.status_code in (200, 201), layout.text
    r = client.post("/training-runs", json={"layout_id": layout.json()["id"], "episodes": [3, 3, 3, 3], "seed": 0})
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    done = wait_until(lambda: (x := client.get(f"/training-runs/{run_id}").json())["status"] not in ("queued", "running") and x, timeout=90)
    assert done["status"] == "succeeded", done
    meta = client.get(f"/policies/{done['policy_id']}").json()["metadata"]
    assert meta["shared_table"] is True and meta["hyperparameters"]["shared_table"] is True
    assert meta["shared_table_source"] == "map: one table when stage 4 trains more than 8 robots, 9 robots"
    assert meta["hyperparameters"]["epsilon_end"] == pytest.approx(0.1)  # as every other run
    assert meta["wait_cost"] == 1.0 and meta["wait_cost_source"] == "default"  # every fleet's (no fleet rule)
    # and, as the CLI's, the tuned lifelong stage after stage 4 (300 episodes for every fleet, at alpha 0.02)
    assert meta["lifelong_stage"]["episodes"] == 300 and meta["hyperparameters"]["lifelong_episodes"] == 300
    assert meta["hyperparameters"]["lifelong_alpha"] == pytest.approx(0.02)
    assert meta["lifelong_stage_source"] == "default: 300 episodes for every fleet, 9 robots"
    assert done["stage_index"] == 4 and done["stage"] == 4 and done["stage_episodes"] == 300
