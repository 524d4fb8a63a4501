"""With WAREHOUSE_API_KEY set (or named keys stored), every endpoint but /healthz wants a key, and a key's
role decides what it may do: viewer reads, operator also runs tasks and fleets, admin does everything."""

import hashlib

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from api.app import create_app
from warehouse.cli import main as cli_main

ADMIN = {"X-API-Key": "s3cret-key"}


@pytest.fixture
def locked(settings):
    with TestClient(create_app(settings.model_copy(update={"api_key": "s3cret-key"}))) as c:
        yield c


def _key(client: TestClient, name: str, role: str) -> dict[str, str]:
    r = client.post("/keys", json={"name": name, "role": role}, headers=ADMIN)
    assert r.status_code == 201, r.text
    return {"X-API-Key": r.json()["token"]}


def test_api_key_is_required(locked):
    assert locked.get("/healthz").status_code == 200
    r = locked.get("/fleets")
    assert r.status_code == 401 and r.json()["field"] == "X-API-Key" and r.headers["www-authenticate"] == "Bearer"
    assert locked.get("/fleets", headers={"X-API-Key": "wrong"}).status_code == 401
    assert locked.get("/fleets", headers=ADMIN).status_code == 200
    assert locked.get("/tasks", headers={"Authorization": "Bearer s3cret-key"}).status_code == 200
    assert locked.post("/tasks", json={"fleet_id": 1, "desk": 0, "goal": 0}).status_code == 401
    # Over plain HTTP a key in the query string is not accepted (it would end up in logs and histories).
    assert locked.get("/fleets?api_key=s3cret-key").status_code == 401


def test_the_stream_is_accepted_then_closed_with_1008_without_the_key(locked):
    # A refused stream is accepted, told why in one `error` message, and closed with 1008: what a browser can see
    # (an HTTP 403 before the handshake reaches a page only as a bare 1006).
    for path, headers in (("/fleets/1/stream", {}), ("/fleets/1/stream?api_key=wrong", {}), ("/fleets/1/stream", {"X-API-Key": "no"})):
        with locked.websocket_connect(path, headers=headers) as ws:
            message = ws.receive_json()
            assert message == {"type": "error", "status": 401, "field": "X-API-Key", "detail": message["detail"]}
            assert "missing or unknown API key" in message["detail"]
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_json()
        assert closed.value.code == 1008 and "API key" in closed.value.reason
    with locked.websocket_connect("/fleets/1/stream", headers=ADMIN) as ws:
        assert ws.receive_json()["type"] == "error"  # let in; there is no fleet 1
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
        assert closed.value.code == 4404
    with locked.websocket_connect("/fleets/1/stream?api_key=s3cret-key") as ws:
        assert ws.receive_json()["detail"].startswith("fleet_id")
    # A browser cannot set headers on a WebSocket: it offers the key as a subprotocol, and "warehouse" is echoed.
    with locked.websocket_connect("/fleets/1/stream", subprotocols=["warehouse", "warehouse.api-key.s3cret-key"]) as ws:
        assert ws.accepted_subprotocol == "warehouse"
        assert ws.receive_json()["detail"].startswith("fleet_id")


def test_roles(locked, policy_bytes):
    viewer, operator = _key(locked, "wall-screen", "viewer"), _key(locked, "dispatch", "operator")
    policy = locked.post("/policies", files={"file": ("p.npz", policy_bytes)}, headers=ADMIN).json()

    # viewer: every read and the stream, nothing else
    for path in ("/fleets", "/tasks", "/policies", "/layouts", "/training-runs", f"/policies/{policy['id']}"):
        assert locked.get(path, headers=viewer).status_code == 200, path
    r = locked.post("/fleets", json={"policy_id": policy["id"], "robots": 2, "humans": 0, "tick_rate_hz": 0}, headers=viewer)
    assert r.status_code == 403 and r.json()["field"] == "X-API-Key", r.text
    assert r.json()["detail"] == "X-API-Key: key 'wall-screen' has role viewer; POST /fleets needs operator or admin"
    assert locked.get("/keys", headers=viewer).status_code == 403

    # operator: fleets and tasks, not policies, layouts, training runs or keys
    fleet = locked.post("/fleets", json={"policy_id": policy["id"], "robots": 2, "humans": 0, "tick_rate_hz": 0}, headers=operator)
    assert fleet.status_code == 201, fleet.text
    task = locked.post("/tasks", json={"fleet_id": fleet.json()["id"], "desk": 0, "goal": 1}, headers=operator)
    assert task.status_code == 201
    assert locked.post(f"/tasks/{task.json()['id']}/cancel", headers=operator).status_code == 200
    assert locked.post(f"/tasks/{task.json()['id']}/cancel", headers=viewer).status_code == 403
    assert locked.post("/policies", files={"file": ("p.npz", policy_bytes)}, headers=operator).status_code == 403
    assert locked.post("/layouts", json={"text": "D.G\nR..\n"}, headers=operator).status_code == 403
    assert locked.post("/training-runs", json={"strategy": "rl", "episodes": [1]}, headers=operator).status_code == 403
    assert locked.post("/keys", json={"name": "mine", "role": "admin"}, headers=operator).status_code == 403
    with locked.websocket_connect(f"/fleets/{fleet.json()['id']}/stream", headers=viewer) as ws:
        assert ws.receive_json()["type"] == "snapshot"

    # a named admin key may do what the settings' key does
    admin2 = _key(locked, "root2", "admin")
    assert locked.post("/layouts", json={"text": "D.G\nR..\n"}, headers=admin2).status_code == 201
    names = {k["name"]: k for k in locked.get("/keys", headers=admin2).json()}
    assert set(names) == {"wall-screen", "dispatch", "root2"} and names["dispatch"]["role"] == "operator"
    assert "token" not in names["dispatch"] and names["dispatch"]["prefix"].startswith("wh_")

    # revoked: the same token is unknown (401, not 403) at once in this process
    assert locked.delete("/keys/wall-screen", headers=admin2).status_code == 204
    assert locked.get("/fleets", headers=viewer).status_code == 401
    assert locked.delete("/keys/wall-screen", headers=admin2).status_code == 404


def test_key_requests_are_validated(locked, row_counts):
    before = row_counts()
    assert locked.post("/keys", json={"name": "x", "role": "root"}, headers=ADMIN).json()["field"] == "role"
    assert locked.post("/keys", json={"name": "has space", "role": "viewer"}, headers=ADMIN).json()["field"] == "name"
    assert locked.post("/keys", json={"name": "n" * 101, "role": "viewer"}, headers=ADMIN).status_code == 422
    assert row_counts() == before
    _key(locked, "twice", "viewer")
    r = locked.post("/keys", json={"name": "twice", "role": "admin"}, headers=ADMIN)
    assert r.status_code == 409 and r.json()["field"] == "name"


def test_keys_are_stored_hashed(locked, db_url):
    token = _key(locked, "hashed", "viewer")["X-API-Key"]
    engine = sa.create_engine(db_url)
    try:
        with engine.connect() as conn:
            row = conn.execute(sa.text("SELECT * FROM api_keys WHERE name = 'hashed'")).mappings().one()
    finally:
        engine.dispose()
    assert row["token_sha256"] == hashlib.sha256(token.encode()).hexdigest()
    assert token not in [str(v) for v in row.values()] and len(token) >= 40


def test_the_service_is_open_until_a_key_exists(client, db_url, capsys, row_counts):
    assert client.get("/fleets").status_code == 200  # no WAREHOUSE_API_KEY, no named key: open, as before
    assert client.get("/keys").json() == []
    # An anonymous request cannot create the first key (and so lock everyone else out).
    before = row_counts()
    r = client.post("/keys", json={"name": "first", "role": "admin"})
    assert r.status_code == 403 and "warehouse keys create" in r.json()["detail"] and r.json()["field"] == "X-API-Key"
    assert row_counts() == before
    assert cli_main(["keys", "create", "--name", "first", "--role", "admin", "--database-url", db_url]) == 0
    token = capsys.readouterr().out.strip()
    client.app.state.warehouse.keys.invalidate()  # as if WAREHOUSE_KEYS_REFRESH_SECONDS had passed
    assert client.get("/fleets").status_code == 401  # the first key switches authentication on
    assert client.get("/fleets", headers={"X-API-Key": token}).status_code == 200
    assert client.post("/keys", json={"name": "second", "role": "viewer"}, headers={"X-API-Key": token}).status_code == 201


def test_cli_create_list_revoke(db_url, settings, capsys):
    assert cli_main(["keys", "create", "--name", "ops", "--role", "operator", "--database-url", db_url]) == 0
    out = capsys.readouterr()
    token = out.out.strip()
    assert token.startswith("wh_") and "shown only now" in out.err
    with TestClient(create_app(settings.model_copy(update={"keys_refresh_seconds": 0.0}))) as c:
        assert c.get("/tasks").status_code == 401
        assert c.get("/tasks", headers={"X-API-Key": token}).status_code == 200
        assert c.post("/layouts", json={"text": "D.G\nR..\n"}, headers={"X-API-Key": token}).status_code == 403

        assert cli_main(["keys", "list", "--database-url", db_url]) == 0
        listed = capsys.readouterr().out
        assert "ops" in listed and "operator" in listed and token[:10] in listed and token not in listed

        assert cli_main(["keys", "create", "--name", "ops", "--role", "viewer", "--database-url", db_url]) == 2
        assert "a key named 'ops' exists" in capsys.readouterr().err
        assert cli_main(["keys", "create", "--name", "wall", "--role", "viewer", "--database-url", db_url]) == 0
        wall = capsys.readouterr().out.strip()
        assert cli_main(["keys", "revoke", "ops", "--database-url", db_url]) == 0
        # Revoked by another process (the CLI): this one re-reads the keys (refresh 0 s here).
        assert c.get("/tasks", headers={"X-API-Key": token}).status_code == 401
        assert c.get("/tasks", headers={"X-API-Key": wall}).status_code == 200
        assert cli_main(["keys", "revoke", "ops", "--database-url", db_url]) == 2
        assert "no key named 'ops'" in capsys.readouterr().err


def test_openapi_declares_the_key(locked):
    doc = locked.get("/openapi.json").json()
    schemes = doc["components"]["securitySchemes"]
    assert schemes["ApiKeyHeader"] == {"type": "apiKey", "in": "header", "name": "X-API-Key", "description": schemes["ApiKeyHeader"]["description"]}
    assert schemes["Bearer"]["type"] == "http" and schemes["Bearer"]["scheme"] == "bearer"
    for path, method in (("/tasks", "post"), ("/fleets", "get"), ("/keys", "post"), ("/policies", "post")):
        assert {"ApiKeyHeader": []} in doc["paths"][path][method]["security"], (path, method)
    assert "security" not in doc["paths"]["/healthz"]["get"]
