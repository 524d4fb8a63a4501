"""Hostile input is refused with a 4xx naming the field, the same on SQLite and PostgreSQL, and writes nothing.

Each case here once answered 500 on one database or both (an OverflowError for
an id past 2**63, PostgreSQL refusing a varchar overflow, NaN or NUL), was
silently accepted (`true` as a desk, a tick rate of 1e-300, 10**12 episodes),
or took the service's memory and event loop with it (an .npz inflating to a
gigabyte, a 3000 x 3000 layout, an unbounded body).
"""

import io
import json
import time
import warnings
import zipfile

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    from fastapi.testclient import TestClient

from api.app import create_app
from api.services.tasks import encode_cursor
from api.settings import Settings
from warehouse.layout import default_layout, generate_layout

BIG = 2**63  # past every id column; ids are 1 to 2**31 - 1 (PostgreSQL's INTEGER), the same on both databases
TOP = 2**31 - 1
PATHS = [
    ("get", "/layouts/{}"), ("get", "/policies/{}"), ("get", "/policies/{}/file"), ("get", "/training-runs/{}"),
    ("post", "/training-runs/{}/cancel"), ("get", "/fleets/{}"), ("get", "/tasks/{}"), ("post", "/tasks/{}/cancel"),
]


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _with_meta(policy_bytes: bytes, change) -> bytes:
    with np.load(io.BytesIO(policy_bytes)) as npz:
        q = np.array(npz["q_tables"])
        meta = json.loads(np.array(npz["metadata"]).astype(np.uint8).tobytes().decode())
    change(meta)
    return _npz(q_tables=q, metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))


@pytest.fixture
def limited(db_url):
    """A client whose limits are small enough to test quickly (the defaults are in docs/service.md)."""

    def make(**limits) -> TestClient:
        settings = Settings(database_url=db_url, tick_rate_hz=0.0, environment="test", lease_seconds=2.0, **limits)
        return TestClient(create_app(settings))

    return make


# ---------------------------------------------------------------- ids past 2**63 (and past 2**31 - 1)
def test_ids_past_the_id_columns_are_422_and_the_largest_is_404(client, make_fleet, row_counts):
    fleet = make_fleet(robots=1, humans=0)
    before = row_counts()
    for method, path in PATHS:
        r = getattr(client, method)(path.format(BIG))
        assert r.status_code == 422, (path, r.text)
        assert r.json()["field"].endswith("_id"), r.json()
        assert getattr(client, method)(path.format(TOP + 1)).status_code == 422
        r = getattr(client, method)(path.format(TOP))
        assert r.status_code == 404, (path, r.text)
        assert getattr(client, method)(path.format(-1)).status_code == 422
    for params in ({"fleet_id": BIG}, {"robot_id": BIG}, {"cursor": encode_cursor(BIG)}, {"cursor": encode_cursor(-1)}):
        r = client.get("/tasks", params=params)
        assert r.status_code == 422 and r.json()["field"] == next(iter(params)), (params, r.text)
    assert client.get("/tasks", params={"fleet_id": TOP, "robot_id": TOP, "cursor": encode_cursor(TOP)}).json()["items"] == []
    bodies = [
        ("/tasks", {"fleet_id": BIG, "desk": 0, "goal": 0}, "fleet_id"),
        ("/tasks", {"fleet_id": fleet["id"], "desk": BIG, "goal": 0}, "desk"),
        ("/fleets", {"policy_id": 2**64}, "policy_id"),
        ("/fleets", {"planner": "baseline", "layout_id": BIG}, "layout_id"),
        ("/training-runs", {"layout_id": BIG}, "layout_id"),
        ("/training-runs", {"seed": BIG, "episodes": [1, 1, 1, 1]}, "seed"),
    ]
    for path, body, field in bodies:
        r = client.post(path, json=body)
        assert r.status_code == 422 and r.json()["field"] == field, (body, r.text)
    assert client.post("/tasks", json={"fleet_id": TOP, "desk": 0, "goal": 0}).status_code == 404
    r = client.post("/policies", files={"file": ("p.npz", b"PK")}, data={"layout_id": str(BIG)})
    assert r.status_code == 422 and r.json()["field"] == "layout_id"
    assert row_counts() == before


# ---------------------------------------------------------------- strings: lengths, NUL, NaN
def test_strings_are_bounded_at_the_schema_and_nul_nan_refused(client, policy_bytes, row_counts):
    text = default_layout().text
    before = row_counts()
    cases = [
        ({"text": text, "name": "x" * 201}, "name"),
        ({"text": text, "name": "a\x00b"}, "name"),
        ({"text": text.replace(".", "\x00", 1)}, "text"),
        ({"text": "D" * 500_001}, "text"),
    ]
    for body, field in cases:
        r = client.post("/layouts", json=body)
        assert r.status_code == 422 and r.json()["field"] == field, (body.get("name"), r.text[:300])
    r = client.post("/policies", files={"file": ("p.npz", policy_bytes)}, data={"name": "n" * 10_000})
    assert r.status_code == 422 and r.json()["field"] == "name"
    r = client.post("/policies", files={"file": ("p.npz", policy_bytes)}, data={"name": "a\x00b"})
    assert r.status_code == 422 and r.json()["field"] == "name"
    metadata_cases = {
        "metadata.strategy": lambda m: m.update(strategy="s" * 500),
        "metadata.notes": lambda m: m.update(notes=float("nan")),
        "metadata.extra": lambda m: m.update(extra=[1.0, float("inf")]),
        "metadata.label": lambda m: m.update(label="a\x00b"),
    }
    for field, change in metadata_cases.items():
        r = client.post("/policies", files={"file": ("p.npz", _with_meta(policy_bytes, change))})
        assert r.status_code == 422, (field, r.text)
        assert r.json()["field"].startswith(field), (field, r.json())
    r = client.post("/tasks", json={"fleet_id": 1, "desk": 0, "goal": 0}, headers={"Idempotency-Key": "k" * 201})
    assert r.status_code == 422 and r.json()["field"] == "Idempotency-Key"
    assert row_counts() == before
    # NaN as a JSON number in a request body is refused too.
    r = client.post("/fleets", content=b'{"policy_id": 1, "tick_rate_hz": NaN}', headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and r.json()["field"] == "tick_rate_hz"


# ---------------------------------------------------------------- strict integers, bounded numbers
def test_integers_are_strict(client, make_fleet, row_counts):
    """Integers as JSON Schema has them: 1 and 1.0 are integers; true, 1.5 and "1" are not."""
    fleet = make_fleet(robots=1, humans=0)
    before = row_counts()
    for change, field in [({"desk": True}, "desk"), ({"desk": 1.5}, "desk"), ({"goal": "1"}, "goal"),
                          ({"fleet_id": str(fleet["id"])}, "fleet_id"), ({"priority": False}, "priority")]:
        r = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 0, **change})
        assert r.status_code == 422 and r.json()["field"] == field, (change, r.text)
    r = client.post("/fleets", json={"policy_id": fleet["policy_id"], "robots": True})
    assert r.status_code == 422 and r.json()["field"] == "robots"
    assert row_counts() == before
    r = client.post("/tasks", json={"fleet_id": float(fleet["id"]), "desk": 0.0, "goal": 1.0})
    assert r.status_code == 201 and (r.json()["desk"], r.json()["goal"]) == (0, 1)


def test_tick_rate_is_bounded(client, policy_bytes, row_counts):
    policy_id = client.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
    before = row_counts()
    for rate in (1e-300, 0.05, -1, 1000.5, 1e308, True):
        r = client.post("/fleets", json={"policy_id": policy_id, "tick_rate_hz": rate})
        assert r.status_code == 422 and r.json()["field"] == "tick_rate_hz", (rate, r.text)
    assert "must be 0" in client.post("/fleets", json={"policy_id": policy_id, "tick_rate_hz": 1e-300}).json()["detail"]
    assert row_counts() == before
    for rate in (0, 0.1, 1000):
        assert client.post("/fleets", json={"policy_id": policy_id, "tick_rate_hz": rate, "robots": 1, "humans": 0}).status_code == 201


def test_a_fleet_that_cannot_run_shows_error_with_the_reason(client, make_fleet, wait_until):
    """A stored rate the runtime cannot tick at (written by an older version): status error, not restarted for ever."""
    from datetime import UTC, datetime, timedelta

    from sqlalchemy import update

    from api.models import FleetRow

    fleet = make_fleet(robots=1, humans=0)
    state = client.app.state.warehouse
    with state.db.transaction() as s:  # the row as an older version could store it; its lease runs out at once
        s.execute(update(FleetRow).where(FleetRow.id == fleet["id"]).values(
            tick_rate_hz=1e-300, owner="gone", lease_until=datetime.now(UTC) - timedelta(seconds=1)))
    detail = wait_until(lambda: (d := client.get(f"/fleets/{fleet['id']}").json())["status"] == "error" and d, timeout=30)
    assert "tick_rate_hz" in detail["error"] and "1e-300" in detail["error"]
    time.sleep(3 * state.supervisor.interval)  # several lease passes: it is not taken back and restarted
    again = client.get(f"/fleets/{fleet['id']}").json()
    assert again["status"] == "error" and again["error"] == detail["error"]
    assert state.fleets.get(fleet["id"]) is None


# ---------------------------------------------------------------- training runs
def test_training_episodes_are_bounded_and_the_queue_too(limited, row_counts, wait_until):
    with limited(max_training_episodes=1000, max_queued_training_runs=1, retry_after_seconds=3) as client:
        before = row_counts()
        for episodes, field in (([10**12], "episodes.0"), ([2**70], "episodes.0"), ([5, 5, 1001, 5], "episodes.2"),
                                ([5, 5, 5, 5, 5], "episodes")):
            r = client.post("/training-runs", json={"strategy": "tl-cl" if len(episodes) > 1 else "rl", "episodes": episodes})
            assert r.status_code == 422 and r.json()["field"] == field, (episodes, r.text)
        assert "WAREHOUSE_MAX_TRAINING_EPISODES" in client.post("/training-runs", json={"strategy": "rl", "episodes": [1001]}).json()["detail"]
        assert row_counts() == before
        items = client.get("/openapi.json").json()["components"]["schemas"]["TrainingRunCreate"]["properties"]["episodes"]["anyOf"][0]
        assert items["items"]["maximum"] == 1000  # the document states the limit in force
        first = client.post("/training-runs", json={"strategy": "rl", "episodes": [1000]})
        assert first.status_code == 202, first.text
        full = client.post("/training-runs", json={"strategy": "rl", "episodes": [5]})
        assert full.status_code == 429 and full.headers["Retry-After"] == "3", full.text
        assert "WAREHOUSE_MAX_QUEUED_TRAINING_RUNS" in full.json()["detail"]
        client.post(f"/training-runs/{first.json()['id']}/cancel")
        wait_until(lambda: client.get(f"/training-runs/{first.json()['id']}").json()["status"] == "cancelled", timeout=60)
        assert client.post("/training-runs", json={"strategy": "rl", "episodes": [5]}).status_code == 202


def test_error_text_never_shows_sql():
    from sqlalchemy.exc import DataError

    from api.errors import public_message

    exc = DataError("INSERT INTO training_runs (episodes) VALUES (%(episodes)s)", {"episodes": "[1180591620717411303424]"},
                    Exception("integer out of range"))
    message = public_message(exc)
    assert "INSERT" not in message and "training_runs" not in message and "1180591620717411303424" not in message
    assert "database error" in message


# ---------------------------------------------------------------- policy files
def _bomb(inflated: int) -> bytes:
    """A valid zip whose one member inflates to `inflated` zero bytes (a few hundred KB on the wire)."""
    buf = io.BytesIO()
    chunk = bytes(1 << 20)
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf, zf.open("q_tables.npy", "w", force_zip64=True) as out:
        for _ in range(inflated // len(chunk)):
            out.write(chunk)
    return buf.getvalue()


def _lying_header() -> bytes:
    """A .npy member whose header declares 8 GB of float64 (10**9 values) but holds almost nothing."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**9,)})
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("q_tables.npy", header.getvalue() + bytes(64))
        zf.writestr("metadata.npy", header.getvalue()[:10])
    return buf.getvalue()


def test_policy_files_inflating_past_the_limit_are_refused_before_inflating(limited, policy_bytes, row_counts):
    with limited(max_policy_inflated_bytes=16 * 1024 * 1024) as client:
        before = row_counts()
        bomb = _bomb(256 * 1024 * 1024)
        assert len(bomb) < 2 * 1024 * 1024
        r = client.post("/policies", files={"file": ("bomb.npz", bomb)})
        assert r.status_code == 422 and r.json()["field"] == "file", r.text
        assert "WAREHOUSE_MAX_POLICY_INFLATED_BYTES" in r.json()["detail"] and str(256 * 1024 * 1024) in r.json()["detail"]
        r = client.post("/policies", files={"file": ("lie.npz", _lying_header())})
        assert r.status_code == 422 and r.json()["field"] == "file" and "declare" in r.json()["detail"], r.text
        assert row_counts() == before
        assert client.post("/policies", files={"file": ("p.npz", policy_bytes)}).status_code == 201  # a real one still fits


def test_junk_files_get_the_real_reason(client, row_counts):
    before = row_counts()
    for junk in (b"PK this is not a zip at all", b"PK\x03\x04" + bytes(100), b"PK\x05\x06junk"):
        r = client.post("/policies", files={"file": ("junk.npz", junk)})
        assert r.status_code == 422 and r.json()["field"] == "file", r.text
        assert "not a valid npz/zip archive" in r.json()["detail"] and "pickle" not in r.json()["detail"]
    assert row_counts() == before


def test_policy_upload_past_its_limit_is_413(limited, row_counts):
    with limited(max_upload_bytes=64 * 1024) as client:
        before = row_counts()
        r = client.post("/policies", files={"file": ("big.npz", b"PK" + bytes(200 * 1024))})
        assert r.status_code == 413, r.text
        assert row_counts() == before


# ---------------------------------------------------------------- layouts
def test_layout_cells_are_capped_before_parsing(limited, row_counts):
    with limited(max_layout_cells=10_000) as client:
        before = row_counts()
        text = generate_layout(width=101, height=100, seed=0).text
        r = client.post("/layouts", json={"text": text})
        assert r.status_code == 422 and r.json()["field"] == "text"
        assert "WAREHOUSE_MAX_LAYOUT_CELLS" in r.json()["detail"] and "100 x 101" in r.json()["detail"]
        assert row_counts() == before
        assert client.post("/layouts", json={"text": generate_layout(width=100, height=100, seed=0).text}).status_code == 201


def test_the_default_cell_cap_admits_lorr_size_maps(client):
    r = client.post("/layouts", json={"text": generate_layout(width=500, height=140, seed=0).text})
    assert r.status_code == 201, r.text[:300]
    assert (r.json()["height"], r.json()["width"]) == (140, 500)


# ---------------------------------------------------------------- bodies and headers
def test_bodies_and_headers_past_their_limit_are_413(limited, row_counts):
    with limited(max_body_bytes=4096, max_header_bytes=2048) as client:
        before = row_counts()
        big = json.dumps({"text": "D" * 5000}).encode()
        r = client.post("/layouts", content=big, headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and r.json()["field"] == "body", r.text

        def chunks():  # no Content-Length: counted as it arrives
            for _ in range(10):
                yield b" " * 1000

        r = client.post("/layouts", content=chunks(), headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and r.json()["field"] == "body", r.text
        r = client.get("/layouts", headers={"X-Padding": "x" * 3000})
        assert r.status_code == 413 and r.json()["field"] == "headers", r.text
        assert row_counts() == before
        assert client.post("/layouts", json={"text": default_layout().text}).status_code == 201


# ---------------------------------------------------------------- queries
def test_empty_cursor_is_the_first_page_and_extreme_dates_answer(client, make_fleet):
    fleet = make_fleet(robots=1, humans=0, tick_rate_hz=0.5)
    ids = [client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": i % 3}).json()["id"] for i in range(3)]
    first = client.get("/tasks", params={"cursor": ""})
    assert first.status_code == 200 and [t["id"] for t in first.json()["items"]] == ids
    early, late = "0001-01-01T00:30:00+01:00", "9999-12-31T23:30:00-01:00"  # outside what UTC can hold
    assert [t["id"] for t in client.get("/tasks", params={"created_after": early}).json()["items"]] == ids
    assert client.get("/tasks", params={"created_before": early}).json()["items"] == []
    assert client.get("/tasks", params={"created_after": late}).json()["items"] == []
    assert [t["id"] for t in client.get("/tasks", params={"created_before": late}).json()["items"]] == ids


def test_unknown_routes_and_methods_answer_the_error_body(client):
    r = client.get("/nowhere")
    assert r.status_code == 404 and set(r.json()) >= {"detail", "field"}
    r = client.delete("/tasks")
    assert r.status_code == 405 and "GET" in r.headers["allow"] and set(r.json()) >= {"detail", "field"}
