"""Schema migrations: a database written by the previous revision is upgraded at start-up and keeps its fleets."""

from datetime import UTC, datetime

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from fastapi.testclient import TestClient

from api.app import create_app
from api.db import alembic_config, downgrade, upgrade
from api.models import Base
from api.settings import Settings
from warehouse.layout import default_layout
from warehouse.policy import load_policy_bytes


def _insert_fleet_at_0001(url: str, policy_bytes: bytes) -> dict[str, int]:
    """A layout, a policy, a running fleet with its robots and a queued task, written as revision 0001 knew them."""
    engine = sa.create_engine(url)
    meta = sa.MetaData()
    meta.reflect(engine)
    t = meta.tables
    assert "planner" not in t["fleets"].c and not t["fleets"].c["policy_id"].nullable
    lay = default_layout()
    policy = load_policy_bytes(policy_bytes)
    now = datetime.now(UTC)
    try:
        with engine.begin() as conn:
            layout_id = conn.execute(sa.insert(t["layouts"]).values(
                name="default", text=lay.text, sha256=lay.sha256, height=lay.height, width=lay.width, n_desks=len(lay.desks),
                n_goals=len(lay.goals), n_shelves=len(lay.shelves), n_robot_starts=len(lay.robot_starts),
                n_human_starts=len(lay.human_starts), created_at=now,
            ).returning(t["layouts"].c.id)).scalar_one()
            policy_id = conn.execute(sa.insert(t["policies"]).values(
                name="old", sha256="0" * 64, size_bytes=len(policy_bytes), layout_id=layout_id, strategy="tl-cl",
                metadata=policy.metadata, file=policy_bytes, created_at=now,
            ).returning(t["policies"].c.id)).scalar_one()
            fleet_id = conn.execute(sa.insert(t["fleets"]).values(
                layout_id=layout_id, policy_id=policy_id, n_robots=2, n_humans=0, tick_rate_hz=0.0, seed=3, status="running",
                tick=7, humans=[], rng_state=None, collisions=0, owner=None, lease_until=None, created_at=now, updated_at=now,
            ).returning(t["fleets"].c.id)).scalar_one()
            for i in range(2):
                conn.execute(sa.insert(t["robots"]).values(
                    fleet_id=fleet_id, index=i, home_desk=i, cell=lay.index(lay.robot_starts[i]), task_id=None, last_action=-1,
                    best_distance=-1, stall=0, moves=0, waits=0, fallbacks=0, step_asides=0, deliveries=0, collisions=0,
                ))
            task_id = conn.execute(sa.insert(t["tasks"]).values(
                fleet_id=fleet_id, desk=0, goal=1, priority=0, status="queued", attempts=0, max_attempts=3,
                created_at=now, updated_at=now,
            ).returning(t["tasks"].c.id)).scalar_one()
            conn.execute(sa.insert(t["task_events"]).values(task_id=task_id, status="queued", tick=7, at=now))
    finally:
        engine.dispose()
    return {"layout": layout_id, "policy": policy_id, "fleet": fleet_id, "task": task_id}


def _head() -> str:
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()
    assert head is not None
    return head


def _revision(url: str) -> str:
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            return str(conn.scalar(sa.text("SELECT version_num FROM alembic_version")))
    finally:
        engine.dispose()


def test_startup_upgrades_a_database_from_the_previous_revision(blank_db_url, policy_bytes, wait_until):
    upgrade(blank_db_url, "0001")
    ids = _insert_fleet_at_0001(blank_db_url, policy_bytes)
    settings = Settings(database_url=blank_db_url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0)
    with TestClient(create_app(settings)) as client:  # run_migrations: the lifespan upgrades to head
        assert _revision(blank_db_url) == _head()
        fleet = client.get(f"/fleets/{ids['fleet']}").json()
        assert fleet["planner"] == "qtable" and fleet["policy_id"] == ids["policy"] and fleet["layout_id"] == ids["layout"]
        assert [r["index"] for r in fleet["robots"]] == [0, 1]
        # The old fleet runs again, rebuilt as a qtable fleet on its policy, and its queued task is dispatched.
        runtime = wait_until(lambda: client.app.state.warehouse.fleets.get(ids["fleet"]))
        assert runtime.ready.wait(10) and runtime.error is None and runtime.sim is not None
        assert runtime.sim.planner == "qtable" and runtime.sim.policy is not None
        wait_until(lambda: client.get(f"/tasks/{ids['task']}").json()["status"] != "queued")
        assert client.get(f"/fleets/{ids['fleet']}").json()["tick"] > 7
        # policy_id is nullable now: a baseline fleet without a policy can be stored next to it.
        r = client.post("/fleets", json={"planner": "baseline", "layout_id": ids["layout"], "robots": 1, "humans": 0})
        assert r.status_code == 201 and r.json()["policy_id"] is None, r.text
    # The schema is exactly what the models describe (no drift between api/models.py and the migrations).
    engine = sa.create_engine(blank_db_url)
    try:
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
        planner = sa.inspect(engine).get_columns("fleets")
    finally:
        engine.dispose()
    assert diff == []
    assert next(c for c in planner if c["name"] == "planner")["default"] is not None  # the server default 'qtable'
    with pytest.raises(RuntimeError, match="baseline planner without a policy"):
        downgrade(blank_db_url, "0001")
    assert _revision(blank_db_url) == _head()  # the refused downgrade changed nothing


def test_downgrade_to_the_previous_revision_keeps_the_fleets(blank_db_url, policy_bytes):
    upgrade(blank_db_url, "0001")
    ids = _insert_fleet_at_0001(blank_db_url, policy_bytes)
    upgrade(blank_db_url)
    downgrade(blank_db_url, "0001")
    assert _revision(blank_db_url) == "0001"
    engine = sa.create_engine(blank_db_url)
    try:
        fleets = sa.Table("fleets", sa.MetaData(), autoload_with=engine)
        assert "planner" not in fleets.c and not fleets.c["policy_id"].nullable
        with engine.connect() as conn:
            assert conn.execute(sa.select(fleets.c.id, fleets.c.policy_id, fleets.c.tick)).all() == [(ids["fleet"], ids["policy"], 7)]
            assert conn.scalar(sa.text("SELECT count(*) FROM robots WHERE fleet_id = :f"), {"f": ids["fleet"]}) == 2
    finally:
        engine.dispose()


def test_api_keys_table_comes_and_goes_with_its_revision(blank_db_url):
    upgrade(blank_db_url, "0002")
    upgrade(blank_db_url, "0004")
    engine = sa.create_engine(blank_db_url)
    try:
        assert "api_keys" in sa.inspect(engine).get_table_names()
        downgrade(blank_db_url, "0002")
        assert "api_keys" not in sa.inspect(engine).get_table_names()
        assert {"fleets", "tasks"} <= set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_task_route_columns_come_and_go_with_their_revision(blank_db_url, policy_bytes):
    upgrade(blank_db_url, "0001")
    ids = _insert_fleet_at_0001(blank_db_url, policy_bytes)
    upgrade(blank_db_url, "0005")
    route = {"route_length", "route_turns", "route_human_min"}
    engine = sa.create_engine(blank_db_url)
    try:
        assert not route & {c["name"] for c in sa.inspect(engine).get_columns("tasks")}
        upgrade(blank_db_url, "0006")
        columns = {c["name"]: c for c in sa.inspect(engine).get_columns("tasks")}
        assert route <= set(columns) and all(columns[name]["nullable"] for name in route)
        with engine.begin() as conn:  # the task written before the revision has no route yet
            assert conn.execute(sa.text("SELECT route_length, route_turns, route_human_min FROM tasks WHERE id = :t"),
                                {"t": ids["task"]}).one() == (None, None, None)
            conn.execute(sa.text("UPDATE tasks SET route_length = 12, route_turns = 3, route_human_min = 1.5"))
        downgrade(blank_db_url, "0005")
        assert _revision(blank_db_url) == "0005"
        inspector = sa.inspect(engine)
        assert not route & {c["name"] for c in inspector.get_columns("tasks")}
        assert {"ix_tasks_dispatch", "ix_tasks_created_at"} <= {i["name"] for i in inspector.get_indexes("tasks")}
        with engine.connect() as conn:
            assert conn.execute(sa.text("SELECT id, status FROM tasks")).all() == [(ids["task"], "queued")]
    finally:
        engine.dispose()
