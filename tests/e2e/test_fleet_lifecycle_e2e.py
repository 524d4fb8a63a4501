"""Stop, start and delete through the Python clients against a real uvicorn, and a stopped fleet across a kill -9."""

import asyncio
import time

import pytest

from curricula.train import train_policy
from warehouse.client import ApiError, AsyncClient, Client

IN_FLIGHT = {"assigned", "picking", "delivering", "returning"}


def _wait(predicate, timeout=60.0):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def tiny_policy() -> bytes:
    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    return policy.to_bytes()


def test_stop_survives_kill_9_then_start_and_delete(start_server, tiny_policy, tmp_path):
    db_url = f"sqlite:///{tmp_path}/lifecycle.db"
    env = {"WAREHOUSE_LEASE_SECONDS": "1"}
    first = start_server(db_url, **env)
    with Client(first.url, timeout=30) as api:
        policy = api.upload_policy(tiny_policy)
        fleet = api.create_fleet(policy.id, robots=3, humans=2, tick_rate_hz=25)
        tasks = [api.create_task(fleet.id, desk=i % 3, goal=(i + 1) % 3) for i in range(5)]
        _wait(lambda: any(t.status in IN_FLIGHT for t in api.iter_tasks(fleet_id=fleet.id)))
        stopped = api.stop_fleet(fleet.id)
        assert stopped.status == "stopped"
        assert all(t.status == "queued" for t in api.iter_tasks(fleet_id=fleet.id))
        with pytest.raises(ApiError) as refused:
            api.delete_fleet(api.create_fleet(policy.id, robots=1, humans=0).id)
        assert refused.value.status_code == 409 and refused.value.field == "status"
    assert first.kill() == -9

    second = start_server(db_url, **env)
    with Client(second.url, timeout=30) as api:
        time.sleep(2.5)  # more than two lease passes: a stopped fleet is not taken over
        again = api.get_fleet(fleet.id)
        assert again.status == "stopped" and again.tick == stopped.tick
        assert {t.id for t in api.iter_tasks(fleet_id=fleet.id)} == {t.id for t in tasks}
        assert api.start_fleet(fleet.id).status == "running"
        done = [api.wait(t.id, timeout=120) for t in tasks]
        assert all(t.status == "completed" for t in done), [(t.id, t.status) for t in done]
        api.stop_fleet(fleet.id)
        api.delete_fleet(fleet.id)
        with pytest.raises(ApiError) as gone:
            api.get_fleet(fleet.id)
        assert gone.value.status_code == 404


def test_async_client_stops_starts_and_deletes(start_server, tiny_policy):
    server = start_server()

    async def scenario() -> None:
        async with AsyncClient(server.url) as api:
            policy = await api.upload_policy(tiny_policy)
            fleet = await api.create_fleet(policy.id, robots=2, humans=1)
            assert (await api.stop_fleet(fleet.id)).status == "stopped"
            assert (await api.start_fleet(fleet.id)).status == "running"
            with pytest.raises(ApiError):
                await api.delete_fleet(fleet.id)
            await api.stop_fleet(fleet.id)
            assert await api.delete_fleet(fleet.id) is None
            assert [f.id for f in await api.list_fleets()] == []

    asyncio.run(scenario())
