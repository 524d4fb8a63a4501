"""The delta stream: a client rebuilds the exact state from a full message plus deltas, and a slow client
is dropped to the latest full message instead of slowing the fleet."""

import asyncio
import json
import threading
import time

from api.services.fleet_runtime import apply_delta, robot_delta


def test_robot_delta_carries_only_what_changed_and_apply_delta_undoes_it():
    old = {"id": 7, "index": 2, "cell": [1, 1], "status": "picking", "task_id": 3, "route": [[1, 2], [1, 3], [2, 3]], "waits": 0}
    moved = {**old, "cell": [1, 2], "route": [[1, 3], [2, 3]]}
    assert robot_delta(old, moved) == {"index": 2, "cell": [1, 2], "route_drop": 1}
    replanned = {**old, "route": [[0, 1]], "waits": 1, "near_human": True}
    assert robot_delta(old, replanned) == {"index": 2, "route": [[0, 1]], "waits": 1, "near_human": True}
    assert robot_delta(old, dict(old)) is None
    shorter = {k: v for k, v in old.items() if k != "waits"}
    assert robot_delta(old, shorter) == {"index": 2, "removed": ["waits"]}
    for new in (moved, replanned, shorter, {**old, "route": []}):
        robots = [{"index": 0}, {"index": 1}, {k: (list(v) if isinstance(v, list) else v) for k, v in old.items()}]
        change = robot_delta(old, new)
        apply_delta(robots, {"robots": [change] if change else []})
        assert robots[2] == new


def _wait_ticks(client, fleet_id: int, n: int) -> None:  # type: ignore[no-untyped-def]
    start = client.get(f"/fleets/{fleet_id}").json()["tick"]
    deadline = time.monotonic() + 30
    while client.get(f"/fleets/{fleet_id}").json()["tick"] < start + n:
        assert time.monotonic() < deadline, "the fleet does not tick"
        time.sleep(0.05)


def test_a_client_rebuilds_every_tick_from_the_first_full_message_and_deltas(client, make_fleet):
    fleet = make_fleet(robots=3, humans=2, tick_rate_hz=20)
    tasks = [{"fleet_id": fleet["id"], "desk": i % 2, "goal": (i + 1) % 2} for i in range(12)]
    assert client.post("/tasks/batch", json={"tasks": tasks}).status_code == 201
    _wait_ticks(client, fleet["id"], 2)
    truth: dict[int, dict[str, object]] = {}
    rebuilt: dict[int, dict[str, object]] = {}
    delta_sizes: list[int] = []
    full_sizes: list[int] = []
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream") as full_ws, \
            client.websocket_connect(f"/fleets/{fleet['id']}/stream?deltas=true") as delta_ws:
        assert full_ws.receive_json()["type"] == "snapshot"
        assert delta_ws.receive_json()["type"] == "snapshot"
        robots: list[dict[str, object]] | None = None
        humans: list[object] = []
        last_seq = None
        fulls = 0
        for _ in range(60):
            m = full_ws.receive_json()
            assert m["full"] is True
            full_sizes.append(len(json.dumps(m)))
            truth[m["seq"]] = {"robots": m["robots"], "humans": m["humans"], "collisions": m["collisions"]}
            d = delta_ws.receive_json()
            if d["full"]:
                fulls += 1
                robots, humans = d["robots"], d["humans"]
            else:
                assert robots is not None, "a delta came before any full message"
                assert d["seq"] == last_seq + 1, "a delta that does not follow the message before it"
                apply_delta(robots, d)
                humans = d.get("humans", humans)
                delta_sizes.append(len(json.dumps(d)))
            last_seq = d["seq"]
            rebuilt[d["seq"]] = {"robots": [dict(r) for r in robots], "humans": humans, "collisions": d["collisions"]}
    common = sorted(set(truth) & set(rebuilt))
    assert len(common) >= 40
    for seq in common:
        assert rebuilt[seq] == truth[seq], f"seq {seq}"
    assert fulls == 1 and len(delta_sizes) == 59
    # A delta leaves out the robots and fields that did not change, and a route that only advanced.
    assert sum(delta_sizes) / len(delta_sizes) < 0.7 * sum(full_sizes) / len(full_sizes)


def test_a_slow_subscriber_is_dropped_to_the_latest_full_message_and_never_slows_the_fleet(client, make_fleet):
    fleet = make_fleet(robots=3, humans=2, tick_rate_hz=20)
    assert client.post("/tasks/batch", json={"tasks": [{"fleet_id": fleet["id"], "desk": 0, "goal": 1}] * 10}).status_code == 201
    runtime = client.app.state.warehouse.fleets.get(fleet["id"])
    assert runtime is not None
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    try:
        sub = runtime.subscribe(loop, maxsize=8, deltas=True)
        tick0 = runtime.tick_stats().tick
        time.sleep(3.0)  # the subscriber reads nothing meanwhile: far more ticks than its queue holds
        stats = runtime.tick_stats()
        assert stats.tick - tick0 > 2 * 8
        assert stats.rate_hz > 0.5 * 20, stats  # the fleet kept its rate (loosely: the test machine may be shared)

        async def drain() -> list[dict[str, object]]:
            return [sub.queue.get_nowait() for _ in range(sub.queue.qsize())]

        waiting = asyncio.run_coroutine_threadsafe(drain(), loop).result(5)
        runtime.unsubscribe(sub)
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
        loop.close()
    assert 0 < len(waiting) <= 8
    assert sub.dropped > 0
    # What waits starts with a full message (the resync after the drop), then deltas that follow it one by one.
    assert waiting[0]["full"] is True
    assert all(not m["full"] for m in waiting[1:])
    seqs = [m["seq"] for m in waiting]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
