"""Log lines: timestamp and level, JSON on request, no API key from a URL, and the service's own events."""

from __future__ import annotations

import io
import json
import logging
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.logs import configure_logging, level_number
from api.security import redact
from api.settings import Settings
from warehouse.layout import default_layout

LOGGERS = ("", "uvicorn", "uvicorn.error", "uvicorn.access", "alembic")


@pytest.fixture
def restore_logging():  # type: ignore[no-untyped-def]
    """configure_logging changes process-wide loggers: put them back afterwards."""
    saved = {name: (list(logging.getLogger(name).handlers), logging.getLogger(name).level, logging.getLogger(name).propagate)
             for name in LOGGERS}
    yield
    for name, (handlers, level, propagate) in saved.items():
        logger = logging.getLogger(name)
        logger.handlers[:] = handlers
        logger.setLevel(level)
        logger.propagate = propagate


def test_text_lines_have_an_utc_timestamp_level_and_logger(restore_logging) -> None:
    out = io.StringIO()
    configure_logging("info", "text", stream=out)
    logging.getLogger("api.fleets").info("fleet %s started", 3)
    logging.getLogger("api.fleets").debug("not shown at info")
    line = out.getvalue().strip()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z INFO +api\.fleets: fleet 3 started", line), line


def test_json_lines_carry_the_extra_fields_and_uvicorn_lines_too(restore_logging) -> None:
    out = io.StringIO()
    configure_logging("debug", "json", stream=out)
    logging.getLogger("api.tasks").info("task %s dispatched", 7, extra={"task_id": 7, "fleet_id": 2})
    logging.getLogger("uvicorn.access").info('%s - "%s %s HTTP/%s" %d', "127.0.0.1:5000", "GET", "/healthz", "1.1", 200)
    try:
        raise ValueError("boom")
    except ValueError:
        logging.getLogger("api").exception("it failed")
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert lines[0]["level"] == "info" and lines[0]["logger"] == "api.tasks" and lines[0]["message"] == "task 7 dispatched"
    assert lines[0]["task_id"] == 7 and lines[0]["fleet_id"] == 2 and lines[0]["time"].endswith("Z")
    assert lines[1]["logger"] == "uvicorn.access" and "GET /healthz" in lines[1]["message"]
    assert lines[2]["level"] == "error" and "ValueError: boom" in lines[2]["exception"]


def test_an_api_key_in_a_url_never_reaches_the_log(restore_logging) -> None:
    out = io.StringIO()
    configure_logging("info", "text", stream=out)
    logging.getLogger("uvicorn.error").info('%s - "WebSocket %s" [accepted]', "127.0.0.1:5000", "/fleets/1/stream?api_key=s3cret&x=1")
    text = out.getvalue()
    assert "s3cret" not in text and "/fleets/1/stream?api_key=[redacted]&x=1" in text
    assert redact("GET /x?API_KEY=abc HTTP/1.1") == "GET /x?API_KEY=[redacted] HTTP/1.1"


def test_log_levels_are_checked() -> None:
    assert level_number("warning") == logging.WARNING and level_number("trace") == logging.DEBUG
    with pytest.raises(ValueError, match="unknown log level 'loud'"):
        level_number("loud")


def test_the_service_logs_its_own_events(tmp_path: Path, caplog, wait_until) -> None:
    caplog.set_level(logging.INFO)
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'events.db'}", tick_rate_hz=0.0, environment="test", lease_seconds=2.0)
    with TestClient(create_app(settings)) as client:
        layout = client.post("/layouts", json={"text": default_layout().text}).json()
        fleet = client.post("/fleets", json={"planner": "baseline", "layout_id": layout["id"], "robots": 1, "humans": 0, "tick_rate_hz": 20}).json()  # slow enough to cancel a task before it completes
        done = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).json()
        wait_until(lambda: client.get(f"/tasks/{done['id']}").json()["status"] == "completed", timeout=60)
        dropped = client.post("/tasks", json={"fleet_id": fleet["id"], "desk": 0, "goal": 1}).json()
        client.post(f"/tasks/{dropped['id']}/cancel")
    messages = [r.getMessage() for r in caplog.records]
    text = "\n".join(messages)
    assert "migrations run: database schema upgraded from an empty database to" in text
    assert f"fleet {fleet['id']} started at tick 0: planner baseline, 1 robots, 0 humans" in text
    assert f"task {done['id']} queued on fleet {fleet['id']}: desk 0 to goal 1, priority 0" in text
    assert f"task {done['id']} dispatched to robot 0 of fleet {fleet['id']}" in text
    assert f"task {done['id']} completed by robot 0 of fleet {fleet['id']}" in text
    assert f"task {dropped['id']} cancelled while" in text
    assert f"fleet {fleet['id']} stopped at tick" in text

    # The next start finds the schema up to date and takes the released fleet over.
    caplog.clear()
    with TestClient(create_app(settings)):
        pass
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert "database schema up to date" in text
    assert f"fleet {fleet['id']} taken over by" in text


def test_a_failed_or_requeued_task_is_a_warning(caplog) -> None:
    from api.db import utcnow
    from api.metrics import Metrics
    from api.services.fleet_runtime import FleetRuntime, PolicyCache
    from warehouse.fleet import TaskChange

    caplog.set_level(logging.INFO)
    metrics = Metrics()
    runtime = FleetRuntime(None, 5, Settings(environment="test"), "owner", PolicyCache(), metrics)  # type: ignore[arg-type]
    runtime._report([
        TaskChange(9, "delivering", "queued", None, 11, 1, "no progress for 400 ticks; re-queued"),
        TaskChange(9, "delivering", "failed", None, 12, 3, "no progress for 400 ticks; attempts used up"),
    ], {}, utcnow())
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert [r.getMessage() for r in warnings] == [
        "task 9 re-queued on fleet 5 at tick 11: no progress for 400 ticks; re-queued",
        "task 9 failed on fleet 5 at tick 12: no progress for 400 ticks; attempts used up",
    ]
    assert warnings[1].task_id == 9 and warnings[1].fleet_id == 5  # type: ignore[attr-defined]
    assert metrics.task_transitions.labels("failed")._value.get() == 1
