"""With WAREHOUSE_API_KEY set, every endpoint but /healthz wants the key."""

import pytest
from fastapi.testclient import TestClient

from api.app import create_app


@pytest.fixture
def locked(settings):
    with TestClient(create_app(settings.model_copy(update={"api_key": "s3cret-key"}))) as c:
        yield c


def test_api_key_is_required(locked):
    assert locked.get("/healthz").status_code == 200
    r = locked.get("/fleets")
    assert r.status_code == 401 and r.json()["field"] == "X-API-Key"
    assert locked.get("/fleets", headers={"X-API-Key": "wrong"}).status_code == 401
    assert locked.get("/fleets", headers={"X-API-Key": "s3cret-key"}).status_code == 200
    assert locked.get("/tasks", headers={"Authorization": "Bearer s3cret-key"}).status_code == 200
    assert locked.post("/tasks", json={"fleet_id": 1, "desk": 0, "goal": 0}).status_code == 401


def test_the_stream_wants_the_key_too(locked):
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as refused, locked.websocket_connect("/fleets/1/stream") as ws:
        ws.receive_json()
    assert refused.value.code == 1008
    with locked.websocket_connect("/fleets/1/stream", headers={"X-API-Key": "s3cret-key"}) as ws:
        assert ws.receive_json()["type"] == "error"  # let in; there is no fleet 1
    with locked.websocket_connect("/fleets/1/stream?api_key=s3cret-key") as ws:
        assert ws.receive_json()["type"] == "error"
