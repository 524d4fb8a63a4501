"""schemathesis 4 against the service, with every check, on SQLite and on PostgreSQL: 0 failures.

`st run --checks all` against uvicorn in a subprocess (real HTTP), all four
phases: the schema's examples, coverage (boundary and negative values of
every parameter), fuzzing, and stateful sequences that follow the document's
links (POST /layouts -> POST /fleets -> POST /tasks -> GET /tasks/{id} ->
POST /tasks/{id}/cancel, ...). tests/api/schemathesis.toml says which 422s a
well-formed request may get and why. The seed is fixed so that a run is
reproducible (`WAREHOUSE_FUZZ_SEED` picks another, `WAREHOUSE_FUZZ_EXAMPLES`
more examples per operation); the server's access log counts the requests.
Hypothesis's `too_slow` health check is off: on a loaded machine it measures
the machine, not the API.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from api.server import start_server_process

CONFIG = Path(__file__).with_name("schemathesis.toml")
SEED = os.environ.get("WAREHOUSE_FUZZ_SEED", "2")
EXAMPLES = os.environ.get("WAREHOUSE_FUZZ_EXAMPLES", "20")
FUZZ_KEY = "fuzz-admin-key-0123456789"
ACCESS = re.compile(r'"(GET|POST|PUT|PATCH|DELETE|HEAD|OPTIONS|TRACE|QUERY) (\S+) HTTP/1\.1" (\d{3})')


def _route(path: str) -> str:
    path = path.split("?", 1)[0]
    return re.sub(r"^/(tasks|fleets|layouts|policies|training-runs)/\d+", r"/\1/{id}", path)


@pytest.mark.slow
def test_schemathesis_all_checks_find_nothing(db_url, tmp_path):
    log = tmp_path / "server.log"
    env = {
        "WAREHOUSE_LOG_LEVEL": "info",  # the access log counts the requests
        "WAREHOUSE_TICK_RATE_HZ": "0",
        "WAREHOUSE_MAX_TRAINING_EPISODES": "50",  # the fuzzer's training runs stay short
        "WAREHOUSE_LEASE_SECONDS": "2",
        # With a key, the ignored_auth check sends every operation without it too and expects 401.
        "WAREHOUSE_API_KEY": FUZZ_KEY,
    }
    report = tmp_path / "report.json"
    st = Path(sys.executable).with_name("st")
    command = [
        str(st), "--config-file", str(CONFIG), "run", "--checks", "all", "-n", EXAMPLES, "--seed", SEED, "-w", "1",
        "--request-timeout", "30", "-H", f"X-API-Key: {FUZZ_KEY}", "--suppress-health-check", "too_slow", "--report", "json", "--report-json-path", str(report), "--no-color",
    ]
    started = time.monotonic()
    server = start_server_process(db_url, env=env, log_path=log)
    try:
        run = subprocess.run([*command, f"{server.url}/openapi.json"], capture_output=True, text=True, timeout=420, cwd=tmp_path)
    finally:
        server.stop()
    elapsed = time.monotonic() - started
    out = run.stdout + run.stderr
    requests = [(m[1], _route(m[2]), int(m[3])) for m in ACCESS.finditer(server.log_text())]
    by_route = Counter((method, route, status) for method, route, status in requests)
    summary = json.loads(report.read_text()) if report.exists() else {}
    cases = summary.get("test_cases", {})
    print(f"\nschemathesis on {db_url.split(':')[0]}: {len(requests)} requests, {cases.get('generated')} test cases, "
          f"{cases.get('with_failures')} with failures, {elapsed:.0f} s; 5xx: {sum(1 for *_, s in requests if s >= 500)}")
    assert run.returncode == 0, "\n".join(line[:400] for line in out.splitlines()[-150:])
    assert summary["exit_code"] == 0 and cases["with_failures"] == 0 and not summary["failures"]
    assert not [r for r in requests if r[2] >= 500], [r for r in requests if r[2] >= 500][:10]
    for phase in ("examples", "coverage", "fuzzing", "stateful"):
        assert summary["phases"][phase]["status"] == "success", (phase, summary["phases"][phase])
    # The stateful chain reached real resources: tasks created, read back and cancelled through the links.
    assert by_route[("POST", "/tasks", 201)] > 0, by_route
    assert by_route[("GET", "/tasks/{id}", 200)] > 0, by_route
    assert by_route[("POST", "/tasks/{id}/cancel", 200)] > 0, by_route
    assert len(requests) > 500
