"""Cross-site requests refused, CORS only for listed origins, a rate limit per key, and no key in the logs."""

import time

import httpx
import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.server import start_server_process
from warehouse.client import ApiError, Client


@pytest.fixture
def queued_task(client, make_fleet):
    """A task on a fleet whose robots cannot reach it before the test is done (tick rate 0.2 Hz)."""
    fleet = make_fleet(robots=1, humans=0, tick_rate_hz=0.2)
    r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1})
    assert r.status_code == 201, r.text
    return r.json()


def _not_cancelled(client: TestClient, task_id: int) -> bool:
    task = client.get(f"/tasks/{task_id}").json()
    return task["status"] != "cancelled" and all(e["status"] != "cancelled" for e in task["events"])


def test_a_cross_site_form_post_cannot_cancel_a_task(client, queued_task, row_counts):
    task_id = queued_task["id"]
    before = row_counts()
    # What an <form method=post action=".../tasks/7/cancel"> on another site sends, and the other "simple" bodies.
    for kwargs, status, field in (
        ({"data": {"confirm": "yes"}}, 415, "Content-Type"),                                             # url-encoded
        ({"files": {"f": ("x.txt", b"x")}}, 415, "Content-Type"),                                         # multipart
        ({"content": b"{}", "headers": {"Content-Type": "text/plain"}}, 415, "Content-Type"),             # text/plain
        ({"content": b"{}"}, 415, "Content-Type"),                                                        # no content type
        ({"headers": {"Origin": "https://evil.example"}}, 403, "Origin"),                                  # fetch, no body
        ({"data": {"a": "b"}, "headers": {"Origin": "https://evil.example"}}, 403, "Origin"),
        ({"headers": {"Sec-Fetch-Site": "cross-site"}}, 403, "Sec-Fetch-Site"),
    ):
        r = client.post(f"/tasks/{task_id}/cancel", **kwargs)
        assert r.status_code == status and r.json()["field"] == field, (kwargs, r.text)
    assert _not_cancelled(client, task_id)
    # Creating a task the same ways is refused too, and nothing is written.
    r = client.post("/tasks", data={"fleet_id": queued_task["fleet_id"], "desk": 0, "goal": 1})
    assert r.status_code == 415 and "application/x-www-form-urlencoded" in r.json()["detail"] and "POST /tasks" in r.json()["detail"]
    r = client.post("/tasks", content=b'{"fleet_id": 1, "desk": 0, "goal": 1}', headers={"Content-Type": "text/plain;charset=UTF-8"})
    assert r.status_code == 415
    after = row_counts()
    # The fleet's dispatcher may assign the task meanwhile (one more task event): the
    # refused requests themselves write nothing, and no cancellation was recorded (checked above).
    moving = ("robots", "fleets", "task_events")
    assert {k: v for k, v in after.items() if k not in moving} == {k: v for k, v in before.items() if k not in moving}
    events = client.get(f"/tasks/{task_id}").json()["events"]
    assert len(events) == after["task_events"] and "cancelled" not in {e["status"] for e in events}
    # The service's own pages (same origin) and ordinary clients are unaffected.
    assert client.post(f"/tasks/{task_id}/cancel", headers={"Origin": "http://testserver"}).json()["status"] == "cancelled"


def test_uploads_still_take_forms_and_nothing_else(client, policy_bytes):
    assert client.post("/policies", files={"file": ("p.npz", policy_bytes)}).status_code == 201
    r = client.post("/policies", content=b"PK...", headers={"Content-Type": "text/plain"})
    assert r.status_code == 415 and "multipart/form-data" in r.json()["detail"] and r.json()["field"] == "Content-Type"
    r = client.post("/policies", json={"file": "x"})
    assert r.status_code == 415
    r = client.post("/policies", files={"file": ("p.npz", policy_bytes)}, headers={"Origin": "https://evil.example"})
    assert r.status_code == 403


def test_cors_is_off_unless_origins_are_listed(client, settings):
    preflight = {"Origin": "https://ui.example", "Access-Control-Request-Method": "POST",
                 "Access-Control-Request-Headers": "x-api-key,content-type"}
    r = client.options("/tasks", headers=preflight)
    assert "access-control-allow-origin" not in r.headers
    assert "access-control-allow-origin" not in client.get("/fleets", headers={"Origin": "https://ui.example"}).headers
    with TestClient(create_app(settings.model_copy(update={"cors_origins": ["https://ui.example"]}))) as listed:
        r = listed.options("/tasks", headers=preflight)
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "https://ui.example"
        assert "x-api-key" in r.headers["access-control-allow-headers"].lower()
        r = listed.get("/fleets", headers={"Origin": "https://ui.example"})
        assert r.headers["access-control-allow-origin"] == "https://ui.example"
        # A listed origin may write; another may not.
        r = listed.post("/tasks", json={"fleet_id": 999, "desk": 0, "goal": 0}, headers={"Origin": "https://ui.example"})
        assert r.status_code == 404, r.text
        r = listed.post("/tasks", json={"fleet_id": 999, "desk": 0, "goal": 0}, headers={"Origin": "https://evil.example"})
        assert r.status_code == 403 and "WAREHOUSE_CORS_ORIGINS" in r.json()["detail"]
        assert "access-control-allow-origin" not in listed.options("/tasks", headers={**preflight, "Origin": "https://evil.example"}).headers


def test_a_stream_opened_by_another_site_is_refused(client, make_fleet):
    from starlette.websockets import WebSocketDisconnect

    fleet = make_fleet(robots=1, humans=0)
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream", headers={"Origin": "https://evil.example"}) as ws:
        message = ws.receive_json()
        assert message["type"] == "error" and message["status"] == 403 and message["field"] == "Origin"
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
        assert closed.value.code == 1008
    with client.websocket_connect(f"/fleets/{fleet['id']}/stream", headers={"Origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "snapshot"


def test_rate_limit_per_key_and_per_client(settings):
    limited = settings.model_copy(update={"api_key": "admin-key", "rate_limit_per_second": 2.0, "rate_limit_burst": 3})
    with TestClient(create_app(limited)) as c:
        admin = {"X-API-Key": "admin-key"}
        viewer = {"X-API-Key": c.post("/keys", json={"name": "v", "role": "viewer"}, headers=admin).json()["token"]}
        time.sleep(1.6)  # the admin bucket refills after creating the key
        answers = [c.get("/fleets", headers=admin) for _ in range(8)]
        codes = [r.status_code for r in answers]
        assert codes[:3] == [200, 200, 200] and 429 in codes[3:], codes
        refused = next(r for r in answers if r.status_code == 429)
        assert refused.json()["field"] == "X-API-Key" and "rate limit of key WAREHOUSE_API_KEY" in refused.json()["detail"]
        assert 1 <= int(refused.headers["retry-after"]) <= 2
        assert c.get("/fleets", headers=viewer).status_code == 200  # another key has its own bucket
        assert c.get("/healthz").status_code == 200  # health checks are never limited
        time.sleep(int(refused.headers["retry-after"]))
        assert c.get("/fleets", headers=admin).status_code == 200  # after Retry-After it is let in again
        # Unknown keys are charged to the client's address: guessing keys runs into the limit too.
        codes = [c.get("/fleets", headers={"X-API-Key": f"guess-{i}"}).status_code for i in range(8)]
        assert codes[:3] == [401, 401, 401] and 429 in codes[3:], codes


def test_rate_limit_per_client_when_open(settings):
    with TestClient(create_app(settings.model_copy(update={"rate_limit_per_second": 1.0, "rate_limit_burst": 2}))) as c:
        codes = [c.get("/tasks").status_code for _ in range(6)]
        assert codes[:2] == [200, 200] and 429 in codes[2:], codes
        with c.websocket_connect("/fleets/1/stream") as ws:  # a stream is one request of the bucket
            message = ws.receive_json()
            assert message["status"] == 429 and message["retry_after"] >= 1


def test_access_log_redacts_keys(db_url, tmp_path):
    """A real uvicorn: the key sent as ?api_key= never reaches its log, neither for HTTP nor for the stream."""
    secret = "wh_do-not-log-this-9f8e7d"
    log = tmp_path / "server.log"
    with start_server_process(db_url, env={"WAREHOUSE_API_KEY": secret, "WAREHOUSE_LOG_LEVEL": "info"}, log_path=log) as server:
        assert httpx.get(f"{server.url}/tasks?api_key={secret}&limit=5").status_code == 401  # not a way to send it over HTTP
        assert httpx.get(f"{server.url}/tasks?limit=5&token={secret}").status_code == 401
        with Client(server.url, api_key=secret) as api:
            assert api.list_fleets() == []
            with pytest.raises(ApiError) as refused:
                next(iter(api.stream(1)))  # let in, but there is no fleet 1
            assert refused.value.status_code == 404
        with Client(server.url, api_key="wrong") as api, pytest.raises(ApiError) as refused:
            next(iter(api.stream(1)))
        assert refused.value.status_code == 401 and refused.value.field == "X-API-Key"
        from websockets.sync.client import connect

        ws_url = server.url.replace("http://", "ws://")
        with connect(f"{ws_url}/fleets/1/stream?api_key={secret}") as ws:
            assert '"fleet_id' in str(ws.recv(timeout=10))
    text = log.read_text()
    assert secret not in text
    assert 'GET /tasks?api_key=[redacted]&limit=5 HTTP/1.1" 401' in text
    assert "token=[redacted]" in text
    assert "/fleets/1/stream?api_key=[redacted]" in text


def test_token_bucket_refills_at_its_rate(monkeypatch):
    from api.services import keys

    now = [100.0]
    monkeypatch.setattr(keys.time, "monotonic", lambda: now[0])
    bucket = keys.RateLimiter(rate=2.0, burst=3)
    assert [bucket.acquire("k") for _ in range(3)] == [0.0, 0.0, 0.0]
    assert bucket.acquire("k") == pytest.approx(0.5)  # empty: the next token in 1/rate seconds
    assert bucket.acquire("other") == 0.0  # buckets are per identity
    now[0] += 0.25
    assert bucket.acquire("k") == pytest.approx(0.25)
    now[0] += 0.25
    assert bucket.acquire("k") == 0.0
    now[0] += 100.0  # a long pause refills only up to the burst
    assert [bucket.acquire("k") for _ in range(4)][3] == pytest.approx(0.5)
    assert keys.RateLimiter(rate=0.0, burst=1).acquire("k") == 0.0  # rate 0: no limit
