"""schemathesis 4 against the service, with every check, on SQLite and on PostgreSQL: 0 failures.

`st run --checks all` against uvicorn in a subprocess (real HTTP), all four
phases: the schema's examples, coverage (boundary and negative values of
every parameter), fuzzing, and stateful sequences that follow the document's
links (POST /layouts -> POST /fleets -> POST /tasks -> GET /tasks/{id} ->
POST /tasks/{id}/cancel, ...). tests/api/schemathesis.toml says which 422s a
well-formed request may get and why. Beside schemathesis's own checks, every
answer the server logged is checked against the statuses its operation
declares (none undocumented), and the run prints its counts: requests, test
cases, failures by check, undocumented statuses, statuses seen. The seed is fixed so that a run is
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
from typing import Any

import httpx
import pytest

from api.server import start_server_process

CONFIG = Path(__file__).with_name("schemathesis.toml")
SEED = os.environ.get("WAREHOUSE_FUZZ_SEED", "2")
EXAMPLES = os.environ.get("WAREHOUSE_FUZZ_EXAMPLES", "20")
TIMEOUT = max(420.0, 21.0 * int(EXAMPLES))
"""Seconds the run may take: about 20 per example per operation on a loaded machine, 420 at least."""
FUZZ_KEY = "fuzz-admin-key-0123456789"
ACCESS = re.compile(r'"(GET|POST|PUT|PATCH|DELETE|HEAD|OPTIONS|TRACE|QUERY) (\S+) HTTP/1\.1" (\d{3})')


def _route(path: str) -> str:
    path = path.split("?", 1)[0]
    return re.sub(r"^/(tasks|fleets|layouts|policies|training-runs)/\d+", r"/\1/{id}", path)


def _undocumented(document: dict[str, Any], requests: list[tuple[str, str, int]]) -> Counter[str]:
    """Answers of an operation the document has whose status it does not declare, by operation and status
    (requests the document has no operation for, such as the fuzzer's unsupported methods, are not counted)."""
    # A literal path wins over a template it also fits (/tasks/batch is not /tasks/{task_id}), as in the router.
    paths = sorted(document["paths"].items(), key=lambda kv: kv[0].count("{"))
    templates = [(re.compile("^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$"), item) for path, item in paths]
    found: Counter[str] = Counter()
    for method, path, status in requests:
        for pattern, item in templates:
            if not pattern.match(path):
                continue
            operation = item.get(method.lower())
            if operation is not None and str(status) not in operation["responses"]:
                found[f"{method} {path} {status}"] += 1
            break
    return found


def _failures_by_check(summary: dict[str, Any]) -> Counter[str]:
    found: Counter[str] = Counter()
    for group in summary.get("failures") or []:  # grouped by the check that failed (its code and title)
        found[f"{group.get('code')}: {group.get('title')}"[:100]] += int(group.get("count") or 1)
    return found


@pytest.mark.slow
@pytest.mark.timeout(TIMEOUT + 180)  # the run, and the server's start and stop around it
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
        document = httpx.get(f"{server.url}/openapi.json", timeout=30).json()
        run = subprocess.run([*command, f"{server.url}/openapi.json"], capture_output=True, text=True, timeout=TIMEOUT, cwd=tmp_path)
    finally:
        server.stop()
    elapsed = time.monotonic() - started
    out = run.stdout + run.stderr
    paths = [(m[1], m[2].split("?", 1)[0], int(m[3])) for m in ACCESS.finditer(server.log_text())]
    requests = [(method, _route(path), status) for method, path, status in paths]
    by_route = Counter((method, route, status) for method, route, status in requests)
    summary = json.loads(report.read_text()) if report.exists() else {}
    cases = summary.get("test_cases", {})
    print(f"\nschemathesis on {db_url.split(':')[0]}: {len(requests)} requests, {cases.get('generated')} test cases, "
          f"{cases.get('with_failures')} with failures, {elapsed:.0f} s; 5xx: {sum(1 for *_, s in requests if s >= 500)}")
    by_check, undocumented = _failures_by_check(summary), _undocumented(document, paths)
    print(f"failures by check: {dict(by_check) or 'none'}; undocumented statuses: {dict(undocumented) or 'none'}")
    print(f"statuses: {dict(sorted(Counter(s for *_, s in requests).items()))}")
    assert run.returncode == 0, "\n".join(line[:400] for line in out.splitlines()[-150:])
    assert summary["exit_code"] == 0 and cases["with_failures"] == 0 and not summary["failures"]
    assert not [r for r in requests if r[2] >= 500], [r for r in requests if r[2] >= 500][:10]
    assert not undocumented, undocumented
    for phase in ("examples", "coverage", "fuzzing", "stateful"):
        assert summary["phases"][phase]["status"] == "success", (phase, summary["phases"][phase])
    # The stateful chain reached real resources: tasks created, resources read back and cancelled through
    # the links. (The fuzzer also stops and deletes fleets, which deletes their tasks: a task created
    # earlier may be gone by the time a link reads it, so reads and cancels count over every resource.)
    assert by_route[("POST", "/tasks", 201)] > 0, by_route
    assert by_route[("GET", "/tasks/{id}", 200)] + by_route[("GET", "/fleets/{id}", 200)] > 0, by_route
    assert by_route[("POST", "/tasks/{id}/cancel", 200)] + by_route[("POST", "/training-runs/{id}/cancel", 200)] > 0, by_route
    assert len(requests) > 500
