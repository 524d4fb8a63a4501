"""Dispatch through the database: highest priority first, then oldest, to the nearest idle robot; restart reconciliation."""

from sqlalchemy import select, update

from api.db import Database
from api.models import RobotRow, TaskRow
from api.schemas import FleetCreate, TaskCreate
from api.services import fleets, policies, tasks
from api.services.fleet_runtime import FleetRuntime, PolicyCache


def _setup(db_url, settings, policy_bytes, robots=3):
    db = Database(db_url)
    with db.session() as s:
        policy, _ = policies.upload_policy(s, policy_bytes, None, None)
        fleet = fleets.create_fleet(s, FleetCreate(policy_id=policy.id, robots=robots, humans=0, tick_rate_hz=0), settings, "test-owner")
    return db, fleet.id


def _task(db, settings, fleet_id, desk, goal, priority=0):
    task, _ = tasks.create_task(db, TaskCreate(fleet_id=fleet_id, desk=desk, goal=goal, priority=priority), settings, None)
    return task.id


def test_priority_then_age_then_nearest_robot(db_url, settings, policy_bytes):
    db, fid = _setup(db_url, settings, policy_bytes, robots=2)
    try:
        low_old = _task(db, settings, fid, desk=1, goal=0, priority=0)
        high = _task(db, settings, fid, desk=1, goal=0, priority=5)
        low_new = _task(db, settings, fid, desk=0, goal=0, priority=0)
        high_far = _task(db, settings, fid, desk=0, goal=1, priority=5)
        rt = FleetRuntime(db, fid, settings, "test-owner", PolicyCache())
        sim = rt._load()
        rt._tick_once(sim)
        with db.session() as s:
            status = dict(list(s.execute(select(TaskRow.id, TaskRow.status))))
            robot_of = dict(list(s.execute(select(TaskRow.id, TaskRow.robot_index))))
        # Two idle robots, two priority-5 tasks: both go first; each to the robot nearest its desk.
        assert status[high] == "assigned" and status[high_far] == "assigned"
        assert status[low_old] == "queued" and status[low_new] == "queued"
        assert robot_of[high] == 1 and robot_of[high_far] == 0
        # Robot 0 finishing first takes the older of the two low-priority tasks.
        for _ in range(2000):
            rt._tick_once(sim)
            with db.session() as s:
                st = dict(list(s.execute(select(TaskRow.id, TaskRow.status))))
            if st[low_old] != "queued" or st[low_new] != "queued":
                break
        assert st[low_old] != "queued" and st[low_new] == "queued"
    finally:
        db.dispose()


def test_reload_resumes_tasks_in_flight_and_requeues_orphans(db_url, settings, policy_bytes):
    db, fid = _setup(db_url, settings, policy_bytes, robots=2)
    try:
        a = _task(db, settings, fid, desk=0, goal=2)
        b = _task(db, settings, fid, desk=1, goal=2)
        # A snapshot on every tick, so the reload below starts from the very last tick.
        every_tick = settings.model_copy(update={"snapshot_seconds": 1e-9})
        rt = FleetRuntime(db, fid, every_tick, "test-owner", PolicyCache())
        sim = rt._load()
        for _ in range(5):
            rt._tick_once(sim)
        held = {r.index: (r.task.id, r.task.status, r.cell) for r in sim.robots if r.task}
        assert len(held) == 2
        # Simulate a robot row that lost its task (e.g. written by an older version): the task is re-queued.
        with db.transaction() as s:
            s.execute(update(RobotRow).where(RobotRow.fleet_id == fid, RobotRow.index == 1).values(task_id=None))
        rt2 = FleetRuntime(db, fid, settings, "test-owner", PolicyCache())
        sim2 = rt2._load()
        assert sim2.tick_count == sim.tick_count
        assert sim2.robots[0].task is not None and (sim2.robots[0].task.id, sim2.robots[0].task.status, sim2.robots[0].cell) == held[0]
        assert sim2.robots[1].task is None
        with db.session() as s:
            orphan = s.get(TaskRow, held[1][0])
            assert orphan.status == "queued" and orphan.robot_id is None
        assert {a, b} == {held[0][0], held[1][0]}
    finally:
        db.dispose()


def test_a_tick_writes_every_robot_in_the_fleet_row_and_only_the_rows_of_robots_whose_task_changed(db_url, settings, policy_bytes):
    """Between snapshots, a tick with task changes writes one fleet row (every robot's state) and the rows of the
    robots named by its changes; a reload resumes from the fleet row exactly, and a stop brings the rows up to it."""
    from api.models import FleetRow
    from api.services.fleet_runtime import FleetManager

    db, fid = _setup(db_url, settings, policy_bytes, robots=3)
    try:
        no_snapshot = settings.model_copy(update={"snapshot_seconds": 1e6})
        rt = FleetRuntime(db, fid, no_snapshot, "test-owner", PolicyCache())
        sim = rt._load()
        for _ in range(3):  # the robots move off their start cells; nothing is written (no task yet, no snapshot due)
            rt._tick_once(sim)
        with db.session() as s:
            start_cells = list(s.scalars(select(RobotRow.cell).where(RobotRow.fleet_id == fid).order_by(RobotRow.index)))
        _task(db, settings, fid, desk=0, goal=2)
        rt.pending.set()
        written_robots: set[int] = set()
        for _ in range(60):
            rt._tick_once(sim)
            written_robots.update({ch.robot for ch in sim.changes if ch.robot is not None})
            state = [list(rt._robot_values(r)) for r in sim.robots]
            with db.session() as s:
                fleet = s.get(FleetRow, fid)
                rows = {r.index: r for r in s.scalars(select(RobotRow).where(RobotRow.fleet_id == fid))}
                if sim.changes:
                    assert fleet.tick == sim.tick_count and fleet.robot_state is not None
                    assert fleet_state(fleet) == state
                for i, row in rows.items():
                    if i not in written_robots:  # a row no task change named keeps its first value
                        assert row.cell == start_cells[i] and row.task_id is None
                    else:  # written with each change of its task: the row's task is the robot's
                        assert row.task_id == state[i][1]
        assert len(written_robots) == 1, "one task, one robot: the other rows are never written between snapshots"
        # A reload resumes every robot from the fleet row's state of its last written tick.
        with db.session() as s:
            last = fleet_state(s.get(FleetRow, fid))
        sim2 = FleetRuntime(db, fid, settings, "test-owner", PolicyCache())._load()
        assert [list(FleetRuntime._robot_values(r)) for r in sim2.robots] == last
        # A stop writes that state into the robot rows and clears the fleet row's copy.
        fleets.stop_fleet(db, FleetManager(db, settings, "test-owner"), fid)
        with db.session() as s:
            assert s.get(FleetRow, fid).robot_state is None
            cells = list(s.scalars(select(RobotRow.cell).where(RobotRow.fleet_id == fid).order_by(RobotRow.index)))
        assert cells == [v[0] for v in last]
    finally:
        db.dispose()


def fleet_state(fleet):
    from api.services.fleets import robot_state_values

    return robot_state_values(fleet)
