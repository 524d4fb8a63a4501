"""GET /metrics: Prometheus text with requests, tasks, queue, fleet tick rate and lag, dispatch latency, deliveries."""

from __future__ import annotations

from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from api.app import create_app
from warehouse.layout import default_layout


def _samples(client) -> dict[tuple[str, frozenset], float]:  # type: ignore[no-untyped-def,type-arg]
    r = client.get("/metrics")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain")
    out = {}
    for family in text_string_to_metric_families(r.text):
        for s in family.samples:
            out[(s.name, frozenset(s.labels.items()))] = s.value
    return out


def _value(samples, name: str, **labels: str) -> float | None:  # type: ignore[no-untyped-def]
    return samples.get((name, frozenset(labels.items())))


def _baseline_fleet(client, rate: float, robots: int = 1) -> int:  # type: ignore[no-untyped-def]
    layout = client.post("/layouts", json={"text": default_layout().text}).json()
    r = client.post("/fleets", json={"planner": "baseline", "layout_id": layout["id"], "robots": robots, "humans": 0, "tick_rate_hz": rate})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def test_requests_are_counted_by_route_template_method_and_status(client) -> None:
    for i in (101, 102, 103):
        assert client.get(f"/fleets/{i}").status_code == 404
    assert client.get("/no/such/page").status_code == 404
    assert client.get("/healthz").status_code == 200
    s = _samples(client)
    assert _value(s, "warehouse_http_requests_total", route="/fleets/{fleet_id}", method="GET", status="404") == 3
    assert _value(s, "warehouse_http_requests_total", route="unmatched", method="GET", status="404") == 1
    assert _value(s, "warehouse_http_requests_total", route="/healthz", method="GET", status="200") == 1
    assert _value(s, "warehouse_http_request_duration_seconds_count", route="/fleets/{fleet_id}", method="GET", status="404") == 3
    # No series per raw path: a scan of ids cannot grow the metrics.
    assert not any("/fleets/101" in str(labels) for _, labels in s)


def test_tasks_by_status_and_queue_length_per_fleet(client) -> None:
    fleet = _baseline_fleet(client, rate=0.05)  # one tick at start, the next in 20 s: the tasks stay queued
    ids = [client.post("/tasks", json={"fleet_id": fleet, "desk": 0, "goal": 1}).json()["id"] for _ in range(3)]
    assert client.post(f"/tasks/{ids[0]}/cancel").status_code == 200
    s = _samples(client)
    label = str(fleet)
    assert _value(s, "warehouse_tasks", fleet_id=label, status="queued") == 2
    assert _value(s, "warehouse_tasks", fleet_id=label, status="cancelled") == 1
    assert _value(s, "warehouse_tasks", fleet_id=label, status="completed") == 0
    assert _value(s, "warehouse_queue_length", fleet_id=label) == 2
    assert _value(s, "warehouse_fleet_target_tick_rate_hz", fleet_id=label) == 0.05
    assert (_value(s, "warehouse_fleet_tick", fleet_id=label) or 0) >= 1
    assert (_value(s, "warehouse_fleet_lag_seconds", fleet_id=label) or 0) >= 0


def test_dispatch_latency_deliveries_and_tick_rate_of_a_running_fleet(client, wait_until) -> None:
    fleet = _baseline_fleet(client, rate=0)
    task = client.post("/tasks", json={"fleet_id": fleet, "desk": 0, "goal": 2}).json()
    wait_until(lambda: client.get(f"/tasks/{task['id']}").json()["status"] == "completed", timeout=60)
    s = _samples(client)
    assert _value(s, "warehouse_deliveries_total", fleet_id=str(fleet)) == 1
    assert _value(s, "warehouse_dispatch_latency_seconds_count") == 1
    assert (_value(s, "warehouse_dispatch_latency_seconds_sum") or -1) >= 0
    for status in ("assigned", "picking", "delivering", "returning", "completed"):
        assert _value(s, "warehouse_task_transitions_total", status=status) == 1, status
    assert (_value(s, "warehouse_fleet_tick_duration_seconds_count") or 0) >= 1
    assert (_value(s, "warehouse_fleet_tick_rate_hz", fleet_id=str(fleet)) or 0) > 0
    assert _value(s, "warehouse_tasks", fleet_id=str(fleet), status="completed") == 1
    assert _value(s, "warehouse_queue_length", fleet_id=str(fleet)) == 0


def test_metrics_need_the_api_key_when_one_is_set(settings) -> None:
    with TestClient(create_app(settings.model_copy(update={"api_key": "metrics-key"}))) as locked:
        assert locked.get("/metrics").status_code == 401
        r = locked.get("/metrics", headers={"Authorization": "Bearer metrics-key"})
        assert r.status_code == 200 and "warehouse_http_requests_total" in r.text


def test_two_apps_in_one_process_keep_their_own_registries(settings) -> None:
    with TestClient(create_app(settings)) as a, TestClient(create_app(settings)) as b:
        a.get("/healthz")
        a.get("/healthz")
        b.get("/healthz")
        assert _value(_samples(a), "warehouse_http_requests_total", route="/healthz", method="GET", status="200") == 2
        assert _value(_samples(b), "warehouse_http_requests_total", route="/healthz", method="GET", status="200") == 1
