"""POST/GET /policies: a policy file is validated by warehouse.policy; refused files write nothing."""

import hashlib
import io
import json

import numpy as np


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _tamper(data: bytes, meta_change=None, q_change=None) -> bytes:
    with np.load(io.BytesIO(data)) as npz:
        q = np.array(npz["q_tables"])
        meta = json.loads(np.array(npz["metadata"]).astype(np.uint8).tobytes().decode())
    if meta_change:
        meta_change(meta)
    if q_change is not None:
        q = q_change(q)
    return _npz(q_tables=q, metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))


def test_upload_list_get_and_download_exact_bytes(client, policy_bytes):
    r = client.post("/policies", files={"file": ("p.npz", policy_bytes)}, data={"name": "tiny"})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["name"] == "tiny"
    assert body["sha256"] == hashlib.sha256(policy_bytes).hexdigest()
    assert body["size_bytes"] == len(policy_bytes)
    assert body["metadata"]["strategy"] == "tl-cl" and body["metadata"]["schedule"] == [5, 5, 5, 5]
    assert body["strategy"] == "tl-cl"
    layout = client.get(f"/layouts/{body['layout_id']}").json()
    assert layout["sha256"] == body["metadata"]["layout_sha256"]
    assert [p["id"] for p in client.get("/policies").json()] == [body["id"]]
    assert client.get(f"/policies/{body['id']}").json()["metadata"]["seed"] == 0
    f = client.get(f"/policies/{body['id']}/file")
    assert f.status_code == 200 and f.content == policy_bytes
    again = client.post("/policies", files={"file": ("p.npz", policy_bytes)})
    assert again.status_code == 200 and again.json()["id"] == body["id"]


def test_malformed_policy_files_are_refused_naming_the_field(client, policy_bytes, row_counts):
    before = row_counts()
    cases = {
        "file": b"this is not an npz file",
        "q_tables": _npz(metadata=np.zeros(3, dtype=np.uint8)),
        "metadata": _npz(q_tables=np.zeros((1, 4, 4)), metadata=np.frombuffer(b"{not json", dtype=np.uint8)),
        "metadata.format_version": _tamper(policy_bytes, meta_change=lambda m: m.update(format_version=99)),
        "metadata.layout_sha256": _tamper(policy_bytes, meta_change=lambda m: m.update(layout_sha256="0" * 64)),
    }
    for field, data in cases.items():
        r = client.post("/policies", files={"file": ("bad.npz", data)})
        assert r.status_code == 422, (field, r.text)
        assert r.json()["field"] == field, (field, r.json())
        assert r.json()["detail"].startswith(f"{field}: ")
    nan = _tamper(policy_bytes, q_change=lambda q: np.where(np.arange(q.size).reshape(q.shape) == 7, np.nan, q))
    r = client.post("/policies", files={"file": ("nan.npz", nan)})
    assert r.status_code == 422 and r.json()["field"] == "q_tables" and "not finite" in r.json()["detail"]
    shape = _tamper(policy_bytes, q_change=lambda q: q[:, :10, :])
    r = client.post("/policies", files={"file": ("shape.npz", shape)})
    assert r.status_code == 422 and r.json()["field"] == "q_tables"
    empty = client.post("/policies", files={"file": ("empty.npz", b"")})
    assert empty.status_code == 422 and empty.json()["field"] == "file"
    no_file = client.post("/policies", data={"name": "x"})
    assert no_file.status_code == 422 and no_file.json()["field"] == "file"
    assert row_counts() == before


def test_policy_for_another_layout_is_refused(client, small_policy_bytes, row_counts):
    layout_id = client.post("/layouts", json={"text": open_default_text()}).json()["id"]
    before = row_counts()
    r = client.post("/policies", files={"file": ("small.npz", small_policy_bytes)}, data={"layout_id": str(layout_id)})
    assert r.status_code == 422
    assert r.json()["field"] == "layout_id" and "another layout" in r.json()["detail"]
    assert row_counts() == before
    missing = client.post("/policies", files={"file": ("small.npz", small_policy_bytes)}, data={"layout_id": "999"})
    assert missing.status_code == 404 and missing.json()["field"] == "layout_id"
    assert row_counts() == before


def open_default_text() -> str:
    from warehouse.layout import default_layout

    return default_layout().text


def test_unknown_policy_is_404(client):
    assert client.get("/policies/42").status_code == 404
    assert client.get("/policies/42/file").status_code == 404
