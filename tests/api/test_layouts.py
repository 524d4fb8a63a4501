"""POST/GET /layouts: validation names line and column, and a refused layout writes nothing."""

from warehouse.layout import default_layout


def test_create_list_get_layout(client, small_layout_text):
    r = client.post("/layouts", json={"text": small_layout_text, "name": "small"})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["name"] == "small" and body["n_desks"] == 2 and body["n_goals"] == 2 and body["width"] == 5
    again = client.post("/layouts", json={"text": small_layout_text})
    assert again.status_code == 200 and again.json()["id"] == body["id"]
    listed = client.get("/layouts").json()
    assert [x["id"] for x in listed] == [body["id"]]
    got = client.get(f"/layouts/{body['id']}").json()
    assert got["text"] == small_layout_text and got["sha256"] == body["sha256"]


def test_default_layout_round_trip(client):
    text = default_layout().text
    r = client.post("/layouts", json={"text": text})
    assert r.status_code == 201
    assert r.json()["sha256"] == default_layout().sha256
    assert r.json()["n_robot_starts"] == 3 and r.json()["n_human_starts"] == 2


def test_invalid_layout_names_line_and_column_and_writes_nothing(client, row_counts):
    before = row_counts()
    r = client.post("/layouts", json={"text": "D..G\n.X..\n"})
    assert r.status_code == 422
    body = r.json()
    assert body["field"] == "text"
    assert body["line"] == 2 and body["column"] == 2
    assert "line 2, column 2" in body["detail"] and "'X'" in body["detail"]
    ragged = client.post("/layouts", json={"text": "D..G\n...\n"})
    assert ragged.status_code == 422 and ragged.json()["line"] == 2
    no_goal = client.post("/layouts", json={"text": "D...\n....\n"})
    assert no_goal.status_code == 422 and "goal" in no_goal.json()["detail"]
    missing = client.post("/layouts", json={})
    assert missing.status_code == 422 and missing.json()["field"] == "text"
    assert row_counts() == before


def test_unknown_layout_is_404(client):
    r = client.get("/layouts/999")
    assert r.status_code == 404 and "999" in r.json()["detail"]


def test_openapi_documents_every_endpoint(client):
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    for path, methods in {
        "/healthz": {"get"}, "/layouts": {"get", "post"}, "/layouts/{layout_id}": {"get"},
        "/policies": {"get", "post"}, "/policies/{policy_id}": {"get"}, "/policies/{policy_id}/file": {"get"},
        "/training-runs": {"get", "post"}, "/training-runs/{run_id}": {"get"}, "/training-runs/{run_id}/cancel": {"post"},
        "/fleets": {"get", "post"}, "/fleets/{fleet_id}": {"get"},
        "/tasks": {"get", "post"}, "/tasks/{task_id}": {"get"}, "/tasks/{task_id}/cancel": {"post"},
    }.items():
        assert methods <= set(paths[path]), path
    assert client.get("/docs").status_code == 200
