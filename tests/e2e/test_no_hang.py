"""The SQLite default under mixed load: /healthz keeps answering while clients upload, repeat and get refused.

The four kinds of client that once hung the server for good (issue: a policy
upload blocking the event loop on SQLite's write lock while the lock's holder
waited for that loop to close its session): policy uploads, a repeated
Idempotency-Key, tasks refused after their first query (404, 409, 422), and
cancelling a task that is already cancelled. Two clients of each kind, for
20 s, against uvicorn in a subprocess with a fleet ticking at 10 Hz.
"""

from __future__ import annotations

import threading
import time
from collections import Counter

import httpx
import pytest

from curricula.train import train_policy
from warehouse.layout import default_layout

DURATION = 20.0
HEALTH_LIMIT = 1.0


@pytest.fixture(scope="module")
def tiny_policy() -> bytes:
    policy, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=0)
    return policy.to_bytes()


@pytest.fixture(scope="module")
def other_policy() -> bytes:
    policy, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=1)
    return policy.to_bytes()


@pytest.mark.slow
def test_healthz_answers_within_a_second_under_the_four_kinds_of_client(start_server, tiny_policy, other_policy):
    server = start_server(WAREHOUSE_TICK_RATE_HZ="10")
    with httpx.Client(base_url=server.url, timeout=30) as api:
        policy = api.post("/policies", files={"file": ("p.npz", tiny_policy)}).json()
        fleet = api.post("/fleets", json={"policy_id": policy["id"], "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()
        body = {"fleet_id": fleet["id"], "desk": 0, "goal": 1}
        assert api.post("/tasks", json=body, headers={"Idempotency-Key": "repeat"}).status_code == 201
        assert api.post("/tasks", json=body, headers={"Idempotency-Key": "taken"}).status_code == 201
        cancelled = api.post("/tasks", json=body).json()
        assert api.post(f"/tasks/{cancelled['id']}/cancel").json()["status"] == "cancelled"

    stop = threading.Event()
    statuses: Counter[tuple[str, int]] = Counter()
    errors: list[str] = []
    lock = threading.Lock()

    def client(kind: str, request) -> None:  # type: ignore[no-untyped-def]
        with httpx.Client(base_url=server.url, timeout=60) as c:
            i = 0
            while not stop.is_set():
                try:
                    r = request(c, i)
                except httpx.HTTPError as exc:
                    with lock:
                        errors.append(f"{kind}: {type(exc).__name__}: {exc}")
                    return
                with lock:
                    statuses[(kind, r.status_code)] += 1
                i += 1

    kinds = {
        "upload": lambda c, i: c.post("/policies", files={"file": ("p.npz", tiny_policy if i % 2 else other_policy)}),
        "repeat-key": lambda c, i: c.post("/tasks", json=body, headers={"Idempotency-Key": "repeat"}),
        "refused": lambda c, i: (
            c.post("/tasks", json={**body, "fleet_id": 10**6}),  # 404 after the fleet lookup
            c.post("/tasks", json={**body, "goal": 2}, headers={"Idempotency-Key": "taken"}),  # 409 after the key lookup
            c.post("/tasks", json={**body, "desk": 99}),  # 422 after the layout lookup
        )[i % 3],
        "cancel-again": lambda c, i: c.post(f"/tasks/{cancelled['id']}/cancel"),
    }
    threads = [threading.Thread(target=client, args=(k, f), daemon=True) for k, f in kinds.items() for _ in range(2)]
    for t in threads:
        t.start()
    worst, polls, slow = 0.0, 0, []
    end = time.monotonic() + DURATION
    with httpx.Client(base_url=server.url, timeout=HEALTH_LIMIT) as health:
        while time.monotonic() < end:
            started = time.monotonic()
            try:
                ok = health.get("/healthz").status_code == 200
            except httpx.TimeoutException:
                ok = False
            elapsed = time.monotonic() - started
            polls += 1
            worst = max(worst, elapsed)
            if not ok or elapsed > HEALTH_LIMIT:
                slow.append(round(time.monotonic() - (end - DURATION), 1))
                if len(slow) >= 3:  # hung: no need to wait for the rest of the 20 s
                    break
            time.sleep(0.1)
    stop.set()
    for t in threads:
        t.join(5)
    print(f"healthz: {polls} polls, worst {worst * 1000:.0f} ms; requests: {sum(statuses.values())}; {dict(statuses)}")
    assert not slow, f"/healthz did not answer within {HEALTH_LIMIT} s at t = {slow} s (worst {worst:.2f} s)"
    assert not errors, errors
    assert not any(alive := [t.name for t in threads if t.is_alive()]), f"clients still blocked: {alive}"
    assert all(code < 500 for _, code in statuses), dict(statuses)
    expected = {"upload": {200, 201}, "repeat-key": {200}, "refused": {404, 409, 422}, "cancel-again": {200}}
    for kind, codes in expected.items():
        seen = {code for k, code in statuses if k == kind}
        assert seen and seen <= codes, (kind, seen)
    assert sum(statuses.values()) > 100, dict(statuses)
