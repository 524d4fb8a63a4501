"""Kill the service with SIGKILL mid-work, start it again on the same database: nothing accepted is lost."""

import time

from warehouse.client import Client
from warehouse.layout import default_layout

RANK = {"queued": 0, "assigned": 1, "picking": 2, "delivering": 3, "returning": 4, "completed": 5}
IN_FLIGHT = {"assigned", "picking", "delivering", "returning"}


def _wait(predicate, timeout=60.0, interval=0.05):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        assert time.monotonic() < deadline, "timed out"
        time.sleep(interval)


def test_tasks_survive_kill_9_and_complete_after_restart(start_server, trained_policy_file, tmp_path):
    db_url = f"sqlite:///{tmp_path}/restart.db"
    env = {"WAREHOUSE_LEASE_SECONDS": "1"}
    first = start_server(db_url, **env)
    with Client(first.url, timeout=30) as api:
        policy = api.upload_policy(trained_policy_file)
        fleet = api.create_fleet(policy.id, robots=3, humans=2, tick_rate_hz=25)
        accepted = [api.create_task(fleet.id, desk=i % 3, goal=(2 * i) % 3, idempotency_key=f"order-{i}") for i in range(10)]
        _wait(lambda: any(t.status in IN_FLIGHT for t in api.iter_tasks(fleet_id=fleet.id)) and api.get_fleet(fleet.id).tick > 30)
        before = {t.id: t.status for t in api.iter_tasks(fleet_id=fleet.id)}
        tick_before = api.get_fleet(fleet.id).tick
    assert first.kill() == -9
    assert not all(s == "completed" for s in before.values()), "the fleet finished before the kill; nothing was tested"

    second = start_server(db_url, **env)
    with Client(second.url, timeout=30) as api:
        after = {t.id: t for t in api.iter_tasks(fleet_id=fleet.id)}
        assert set(after) == {t.id for t in accepted}, "an accepted task was lost"
        for task_id, status in before.items():
            t = api.get_task(task_id)  # the fleet may already be ticking again: read status and history together
            history = [e.status for e in t.events]
            assert history[0] == "queued" and history[-1] == t.status
            if t.status in IN_FLIGHT:
                assert t.robot_index is not None
            if "queued" not in history[1:]:  # not re-queued: never goes backwards
                assert RANK[t.status] >= RANK[status], (task_id, status, t.status)
        # The same Idempotency-Key still names the same task: no duplicate after the restart.
        again = api.create_task(fleet.id, desk=0, goal=0, idempotency_key="order-0")
        assert again.id == accepted[0].id
        assert len(list(api.iter_tasks(fleet_id=fleet.id))) == 10
        # The fleet comes back where it was and goes on; everything completes.
        _wait(lambda: api.get_fleet(fleet.id).tick > tick_before + 5, timeout=30)
        done = [api.wait(t.id, timeout=120) for t in accepted]
        assert all(t.status == "completed" for t in done), [(t.id, t.status) for t in done]
        detail = api.get_fleet(fleet.id)
        assert detail.totals is not None and detail.totals.collisions == 0 and detail.collisions == 0
        assert detail.totals.deliveries >= 10


def test_baseline_fleet_without_a_policy_survives_kill_9_with_its_planner(start_server, tmp_path):
    db_url = f"sqlite:///{tmp_path}/baseline.db"
    env = {"WAREHOUSE_LEASE_SECONDS": "1"}
    first = start_server(db_url, **env)
    with Client(first.url, timeout=30) as api:
        layout = api.create_layout(default_layout().text, name="default")
        fleet = api.create_fleet(planner="baseline", layout_id=layout.id, robots=3, humans=2, tick_rate_hz=25)
        assert fleet.planner == "baseline" and fleet.policy_id is None
        accepted = [api.create_task(fleet.id, desk=i % 3, goal=(i + 2) % 3) for i in range(8)]
        _wait(lambda: any(t.status in IN_FLIGHT for t in api.iter_tasks(fleet_id=fleet.id)) and api.get_fleet(fleet.id).tick > 20)
        tick_before = api.get_fleet(fleet.id).tick
    assert first.kill() == -9

    second = start_server(db_url, **env)
    with Client(second.url, timeout=30) as api:
        _wait(lambda: api.get_fleet(fleet.id).tick > tick_before + 5, timeout=30)
        again = api.get_fleet(fleet.id)
        assert again.planner == "baseline" and again.policy_id is None and again.status == "running"
        done = [api.wait(t.id, timeout=120) for t in accepted]
        assert all(t.status == "completed" for t in done), [(t.id, t.status) for t in done]
        detail = api.get_fleet(fleet.id)
        assert detail.totals is not None and detail.totals.collisions == 0 and detail.collisions == 0
        assert detail.totals.deliveries == 8
