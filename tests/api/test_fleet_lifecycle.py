"""POST /fleets/{id}/stop, POST /fleets/{id}/start, DELETE /fleets/{id}, and what a fleet writes when."""

import time

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, select

from api.app import create_app
from api.models import FleetRow, RobotRow, TaskEventRow, TaskRow
from warehouse.fleet import IN_FLIGHT


def _tasks(client, fleet_id):
    return {t["id"]: t for t in client.get("/tasks", params={"fleet_id": fleet_id, "limit": 500}).json()["items"]}


def _db_fleet_tick(db_url, fleet_id):
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            return conn.scalar(select(FleetRow.tick).where(FleetRow.id == fleet_id))
    finally:
        engine.dispose()


def test_stop_requeues_tasks_in_flight_and_the_fleet_stays_still(client, make_fleet, wait_until):
    fleet = make_fleet(robots=3, humans=2, tick_rate_hz=20)
    fid = fleet["id"]
    posted = [client.post("/tasks", json={"fleet_id": fid, "desk": i % 3, "goal": (i + 1) % 3}).json() for i in range(6)]
    wait_until(lambda: any(t["status"] in IN_FLIGHT for t in _tasks(client, fid).values()))
    r = client.post(f"/fleets/{fid}/stop")
    assert r.status_code == 200, r.text
    stopped = r.json()
    assert stopped["status"] == "stopped"
    assert [rb["status"] for rb in stopped["robots"]] == ["idle"] * 3
    assert client.app.state.warehouse.fleets.get(fid) is None
    after = _tasks(client, fid)
    assert set(after) == {t["id"] for t in posted}, "a task was lost"
    assert not [t for t in after.values() if t["status"] in IN_FLIGHT]
    requeued = [t for t in after.values() if t["status"] == "queued" and t["attempts"] == 0]
    for t in requeued:
        detail = client.get(f"/tasks/{t['id']}").json()
        if len(detail["events"]) > 1:  # it had been assigned: the stop put it back, with a note saying so
            assert detail["events"][-1]["status"] == "queued"
            assert detail["events"][-1]["note"].startswith("re-queued: its fleet was stopped")
            assert detail["robot_index"] is None
    assert any(len(client.get(f"/tasks/{t['id']}").json()["events"]) > 1 for t in requeued), "nothing was in flight at the stop"
    tick = stopped["tick"]
    time.sleep(0.6)
    again = client.post(f"/fleets/{fid}/stop")  # stopping a stopped fleet changes nothing
    assert again.status_code == 200 and again.json()["status"] == "stopped" and again.json()["tick"] == tick
    assert client.get(f"/fleets/{fid}").json()["tick"] == tick
    # Tasks may still be posted; they wait, queued, for the start.
    extra = client.post("/tasks", json={"fleet_id": fid, "desk": 0, "goal": 2})
    assert extra.status_code == 201
    time.sleep(0.3)
    assert client.get(f"/tasks/{extra.json()['id']}").json()["status"] == "queued"

    r = client.post(f"/fleets/{fid}/start")
    assert r.status_code == 200 and r.json()["status"] == "running", r.text
    assert client.post(f"/fleets/{fid}/start").json()["status"] == "running"  # starting a running fleet changes nothing
    ids = [t["id"] for t in posted] + [extra.json()["id"]]
    wait_until(lambda: all(_tasks(client, fid)[i]["status"] == "completed" for i in ids), timeout=120)
    detail = client.get(f"/fleets/{fid}").json()
    assert detail["tick"] > tick and detail["collisions"] == 0


def test_a_task_stopped_on_its_way_back_is_completed_not_delivered_twice(client, make_fleet, wait_until):
    fleet = make_fleet(robots=1, humans=0, tick_rate_hz=20)
    fid = fleet["id"]
    task = client.post("/tasks", json={"fleet_id": fid, "desk": 0, "goal": 2}).json()
    wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] == "returning", timeout=60, interval=0.02)
    stopped = client.post(f"/fleets/{fid}/stop").json()
    detail = client.get(f"/tasks/{task['id']}").json()
    assert detail["status"] == "completed" and detail["finished_at"] is not None
    assert [e["status"] for e in detail["events"]] == ["queued", "assigned", "picking", "delivering", "returning", "completed"]
    assert detail["events"][-1]["note"].startswith("completed: its object was delivered")
    assert stopped["totals"]["deliveries"] == 1 and stopped["robots"][0]["status"] == "idle"
    assert client.post(f"/fleets/{fid}/start").json()["status"] == "running"
    time.sleep(0.5)  # nothing left to do: the robot does not fetch the object again
    assert client.get(f"/fleets/{fid}").json()["totals"]["deliveries"] == 1
    assert client.get(f"/tasks/{task['id']}").json()["status"] == "completed"


def test_delete_only_a_stopped_fleet(client, make_fleet, row_counts):
    keep = make_fleet(robots=2, humans=1)
    fleet = make_fleet(robots=2, humans=1)
    fid = fleet["id"]
    task = client.post("/tasks", json={"fleet_id": fid, "desk": 0, "goal": 1}).json()
    r = client.delete(f"/fleets/{fid}")
    assert r.status_code == 409 and r.json()["field"] == "status" and "stop it first" in r.json()["detail"]
    assert client.get(f"/fleets/{fid}").json()["status"] == "running"
    assert client.post(f"/fleets/{fid}/stop").status_code == 200
    before = row_counts()
    assert client.delete(f"/fleets/{fid}").status_code == 204
    after = row_counts()
    assert after["fleets"] == before["fleets"] - 1 and after["robots"] == before["robots"] - 2
    assert after["tasks"] == before["tasks"] - 1 and after["task_events"] < before["task_events"]
    assert client.get(f"/fleets/{fid}").status_code == 404
    assert client.get(f"/tasks/{task['id']}").status_code == 404
    assert [f["id"] for f in client.get("/fleets").json()] == [keep["id"]]
    r = client.post("/tasks", json={"fleet_id": fid, "desk": 0, "goal": 1})
    assert r.status_code == 404 and r.json()["field"] == "fleet_id"
    for method, path in (("delete", f"/fleets/{fid}"), ("post", f"/fleets/{fid}/stop"), ("post", f"/fleets/{fid}/start")):
        r = client.request(method.upper(), path)
        assert r.status_code == 404 and r.json()["field"] == "fleet_id", (method, path, r.text)


def test_a_stopped_fleet_stays_stopped_across_a_restart(settings, policy_bytes, wait_until):
    with TestClient(create_app(settings)) as client:
        pid = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
        stopped = client.post("/fleets", json={"policy_id": pid, "robots": 2, "humans": 1, "tick_rate_hz": 20}).json()  # slow enough that the task is still in flight when stopped
        running = client.post("/fleets", json={"policy_id": pid, "robots": 2, "humans": 1, "tick_rate_hz": 0}).json()
        task = client.post("/tasks", json={"fleet_id": stopped["id"], "desk": 0, "goal": 1}).json()
        wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] != "queued")
        tick = client.post(f"/fleets/{stopped['id']}/stop").json()["tick"]
    with TestClient(create_app(settings)) as client:
        state = client.app.state.warehouse
        wait_until(lambda: state.fleets.get(running["id"]) is not None)
        state.supervisor.pass_once()
        time.sleep(0.3)
        assert state.fleets.get(stopped["id"]) is None
        detail = client.get(f"/fleets/{stopped['id']}").json()
        assert detail["status"] == "stopped" and detail["tick"] == tick
        assert client.get(f"/tasks/{task['id']}").json()["status"] == "queued"
        assert client.post(f"/fleets/{stopped['id']}/start").json()["status"] == "running"
        wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] == "completed", timeout=120)
    with TestClient(create_app(settings)) as client:  # and a started fleet is taken back after the next restart
        state = client.app.state.warehouse
        wait_until(lambda: state.fleets.get(stopped["id"]) is not None)


def test_a_fleet_run_by_another_process_ends_when_stopped(client, make_fleet, settings, wait_until):
    from api.services.fleet_runtime import FleetRuntime, LeaseLost, PolicyCache

    fleet = make_fleet(robots=2, humans=1)
    state = client.app.state.warehouse
    other = FleetRuntime(state.db, fleet["id"], settings, state.owner, PolicyCache())  # what a second process would hold
    sim = other._load()
    assert client.post(f"/fleets/{fleet['id']}/stop").status_code == 200
    other._next_snapshot = 0.0  # a write is due
    try:
        other._tick_once(sim)
    except LeaseLost:
        pass
    else:
        raise AssertionError("the stopped fleet's row accepted a write")


def test_concurrent_starts_run_one_thread_of_a_fleet(client, make_fleet, wait_until):
    """A start request and the lease supervisor's take-over at the same moment: one thread, not two."""
    import threading

    fleet = make_fleet(robots=2, humans=1)
    manager = client.app.state.warehouse.fleets
    assert manager.stop(fleet["id"])
    barrier = threading.Barrier(8)
    got = []

    def start():
        barrier.wait()
        got.append(manager.start(fleet["id"]))

    threads = [threading.Thread(target=start) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({id(rt) for rt in got}) == 1
    assert [t.name for t in threading.enumerate()].count(got[0].name) == 1


def test_a_thread_reloading_after_a_stop_leaves_the_tasks_alone(client, make_fleet, settings, wait_until):
    """A thread that reloads (after a database error) a fleet stopped or taken over meanwhile ends without touching it."""
    from api.services.fleet_runtime import FleetRuntime, LeaseLost, PolicyCache

    fleet = make_fleet(robots=2, humans=1)
    state = client.app.state.warehouse
    assert client.post(f"/fleets/{fleet['id']}/stop").status_code == 200
    task = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).json()
    stale = FleetRuntime(state.db, fleet["id"], settings, state.owner, PolicyCache())
    with pytest.raises(LeaseLost):
        stale._load()
    assert client.get(f"/tasks/{task['id']}").json()["status"] == "queued"


def test_task_changes_are_written_at_once_positions_as_snapshots(db_url, settings, policy_bytes, wait_until):
    rare = settings.model_copy(update={"snapshot_seconds": 3600.0})
    with TestClient(create_app(rare)) as client:
        pid = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
        fid = client.post("/fleets", json={"policy_id": pid, "robots": 2, "humans": 1, "tick_rate_hz": 0}).json()["id"]
        runtime = client.app.state.warehouse.fleets.get(fid)
        assert runtime is not None
        wait_until(lambda: runtime.sim is not None and runtime.sim.tick_count > 20)
        assert _db_fleet_tick(db_url, fid) == 0, "an idle fleet wrote a tick before its snapshot was due"
        task = client.post("/tasks", json={"fleet_id": fid, "desk": 0, "goal": 1}).json()
        done = wait_until(lambda: (t := client.get(f"/tasks/{task['id']}").json())["status"] == "completed" and t, timeout=120)
        assert [e["status"] for e in done["events"]] == ["queued", "assigned", "picking", "delivering", "returning", "completed"]
        # Each change was committed with the robot rows of its tick: the robot that delivered says so.
        engine = create_engine(db_url)
        try:
            with engine.connect() as conn:
                delivered = conn.scalar(select(func.sum(RobotRow.deliveries)).where(RobotRow.fleet_id == fid))
                events = conn.scalar(select(func.count()).select_from(TaskEventRow).join(TaskRow).where(TaskRow.fleet_id == fid))
        finally:
            engine.dispose()
        assert delivered == 1 and events == 6
        last_tick = runtime.sim.tick_count if runtime.sim is not None else 0
    # A clean shutdown writes the last state.
    assert _db_fleet_tick(db_url, fid) >= last_tick


def _owner(db_url, fleet_id):
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            return conn.execute(select(FleetRow.owner, FleetRow.status).where(FleetRow.id == fleet_id)).one()
    finally:
        engine.dispose()


@pytest.mark.slow
def test_two_processes_stop_on_one_start_on_the_other(db_url, policy_bytes, tmp_path, wait_until):
    """Two uvicorn processes on one database: a stop sent to either ends the fleet; a start moves it; tasks posted anywhere run."""
    from api.server import start_server_process
    from warehouse.client import Client

    env = {"WAREHOUSE_LOG_LEVEL": "warning", "WAREHOUSE_LEASE_SECONDS": "2"}
    a = start_server_process(db_url, env={**env, "WAREHOUSE_INSTANCE_NAME": "proc-a"}, log_path=tmp_path / "a.log")
    try:
        b = start_server_process(db_url, env={**env, "WAREHOUSE_INSTANCE_NAME": "proc-b", "WAREHOUSE_RUN_MIGRATIONS": "false"},
                                 log_path=tmp_path / "b.log")
        try:
            with Client(a.url, timeout=30) as api_a, Client(b.url, timeout=30) as api_b:
                policy = api_a.upload_policy(policy_bytes)
                fleet = api_a.create_fleet(policy.id, robots=3, humans=2, tick_rate_hz=25)
                assert _owner(db_url, fleet.id) == ("proc-a", "running")
                first = [api_b.create_task(fleet.id, desk=i % 3, goal=(i + 2) % 3) for i in range(4)]  # posted to B, run by A
                wait_until(lambda: any(api_a.get_task(t.id).status in IN_FLIGHT for t in first))
                stopped = api_b.stop_fleet(fleet.id)  # B stops A's fleet
                assert stopped.status == "stopped" and _owner(db_url, fleet.id) == (None, "stopped")
                time.sleep(2.5)  # A's thread ends at its next write; nobody takes the fleet over
                assert _owner(db_url, fleet.id) == (None, "stopped")
                assert api_a.get_fleet(fleet.id).tick == stopped.tick
                assert api_b.start_fleet(fleet.id).status == "running"
                assert _owner(db_url, fleet.id) == ("proc-b", "running")
                second = [api_a.create_task(fleet.id, desk=i % 3, goal=i % 3) for i in range(3)]  # posted to A, run by B
                done = [api_a.wait(t.id, timeout=120) for t in first + second]
                assert [t.status for t in done] == ["completed"] * len(done)
                for t in done:
                    statuses = [e.status for e in t.events]
                    # One robot at a time: every assignment is followed by its own steps, never a second "assigned" in a row.
                    assert all(not (x == "assigned" and y == "assigned") for x, y in zip(statuses, statuses[1:], strict=False)), statuses
                assert _owner(db_url, fleet.id) == ("proc-b", "running")
                detail = api_b.get_fleet(fleet.id)
                assert detail.collisions == 0 and detail.totals is not None and detail.totals.deliveries == len(done)
        finally:
            b.stop()
    finally:
        a.stop()
