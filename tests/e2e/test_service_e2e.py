"""Through real HTTP: uvicorn in a subprocess, the Python client, a really trained policy."""

import asyncio
import hashlib
from contextlib import closing

from warehouse.client import ApiError, AsyncClient, Client

LIFECYCLE = ["queued", "assigned", "picking", "delivering", "returning", "completed"]


def test_three_robots_two_humans_complete_ten_deliveries(start_server, trained_policy_file):
    server = start_server()
    with Client(server.url, timeout=30) as api:
        assert api.healthz().status == "ok"
        policy = api.upload_policy(trained_policy_file)
        assert policy.sha256 == hashlib.sha256(trained_policy_file.read_bytes()).hexdigest()
        assert api.download_policy(policy.id) == trained_policy_file.read_bytes()
        fleet = api.create_fleet(policy.id, robots=3, humans=2, tick_rate_hz=0)
        tasks = [api.create_task(fleet.id, desk=i % 3, goal=(i + 1) % 3, priority=i % 3) for i in range(10)]
        done = [api.wait(t.id, timeout=120) for t in tasks]
        for t in done:
            assert t.status == "completed", t
            assert [e.status for e in t.events] == LIFECYCLE
            assert t.robot_index in (0, 1, 2)
        detail = api.get_fleet(fleet.id)
        assert detail.totals is not None
        assert detail.collisions == 0 and detail.totals.collisions == 0
        assert detail.totals.deliveries == 10 and detail.totals.tasks["completed"] == 10
        assert all(r.collisions == 0 for r in detail.robots)
        # The stream: a snapshot, then consecutive ticks with robots and humans.
        messages = []
        with closing(api.stream(fleet.id)) as stream:
            for message in stream:
                messages.append(message)
                if len(messages) == 6:
                    break
        assert messages[0]["type"] == "snapshot" and messages[0]["fleet"]["id"] == fleet.id
        ticks = [m["tick"] for m in messages[1:]]
        assert ticks == sorted(ticks) and all(len(m["robots"]) == 3 and len(m["humans"]) == 2 for m in messages[1:])
        # Errors carry the status and the server's message.
        try:
            api.create_task(fleet.id, desk=9, goal=0)
        except ApiError as exc:
            assert exc.status_code == 422 and exc.field == "desk" and "desk" in exc.message
        else:
            raise AssertionError("expected an ApiError")
        try:
            api.create_task(4242, desk=0, goal=0)
        except ApiError as exc:
            assert exc.status_code == 404 and exc.field == "fleet_id"
        else:
            raise AssertionError("expected an ApiError")
        page = api.list_tasks(fleet_id=fleet.id, status="completed", limit=4)
        assert len(page.items) == 4 and page.next_cursor
        assert [t.id for t in api.iter_tasks(fleet_id=fleet.id, limit=3)] == [t.id for t in tasks]

    async def async_round() -> None:
        async with AsyncClient(server.url) as aapi:
            task = await aapi.create_task(fleet.id, desk=1, goal=2, idempotency_key="async-1")
            again = await aapi.create_task(fleet.id, desk=1, goal=2, idempotency_key="async-1")
            assert again.id == task.id
            finished = await aapi.wait(task.id, timeout=60)
            assert finished.status == "completed"

    asyncio.run(async_round())
