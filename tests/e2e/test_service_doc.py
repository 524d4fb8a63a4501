"""The curl session of docs/service.md, run as it stands against a live server on a fresh database.

Every fenced ```bash block between the `curl-examples` markers runs, in order, in one folder holding
the `policy.npz` the session uploads, with real curl against uvicorn on a fresh SQLite file. A
shim on PATH hands each call to the real curl with `--write-out` on stderr, so that every HTTP
status is seen without changing what the command prints. Each block must exit 0 and every call
answer 2xx, unless its first line says otherwise (`# expect: exit 28, HTTP 101`).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import httpx
import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "service.md"
START, END = "<!-- curl-examples:start -->", "<!-- curl-examples:end -->"
BLOCK = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)
EXPECT = re.compile(r"^# expect: exit (\d+), HTTP (\d{3})$")
STATUS = re.compile(r"^curl-status (\d{3})$", re.M)

pytestmark = pytest.mark.slow


def doc_blocks(text: str) -> list[str]:
    """The ```bash blocks of the marked section of `text`."""
    assert text.count(START) == 1 and text.count(END) == 1, f"{DOC.name}: the curl-examples markers"
    section = text[text.index(START):text.index(END)]
    blocks = BLOCK.findall(section)
    assert blocks, f"{DOC.name}: no ```bash block between the curl-examples markers"
    return blocks


def test_the_section_covers_the_common_calls() -> None:
    text = "\n".join(doc_blocks(DOC.read_text(encoding="utf-8")))
    for call in ("-X POST \"$BASE/layouts\"", "-F file=@policy.npz", "-X POST \"$BASE/fleets\"",
                 "-X POST \"$BASE/tasks\"", "-X POST \"$BASE/tasks/batch\"", "\"$BASE/tasks/1\"", "/fleets/1/stream", "\"$BASE/metrics\""):
        assert call in text, call


def test_curl_examples_run_against_a_fresh_database(start_server, trained_policy_file: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    real_curl = shutil.which("curl")
    assert real_curl, "curl not found"
    server = start_server(db_url=f"sqlite:///{tmp_path}/fresh.db")
    work = tmp_path / "session"
    work.mkdir()
    shutil.copy(trained_policy_file, work / "policy.npz")
    shim_dir = tmp_path / "shim"
    shim_dir.mkdir()
    shim = shim_dir / "curl"
    shim.write_text(f"#!/bin/sh\nexec {real_curl} --write-out '%{{stderr}}curl-status %{{http_code}}\\n' \"$@\"\n")
    shim.chmod(0o755)
    env = {**os.environ, "PATH": f"{shim_dir}:{os.environ['PATH']}", "BASE": server.url}
    env.pop("WAREHOUSE_API_KEY", None)

    variables: list[str] = []
    for block in doc_blocks(DOC.read_text(encoding="utf-8")):
        first = block.splitlines()[0]
        expect = EXPECT.match(first)
        want_exit, want_http = (int(expect[1]), expect[2]) if expect else (0, None)
        # Each block runs in a shell of its own, after the variables the blocks before it set.
        script = "set -o pipefail\n" + "".join(f"{line}\n" for line in variables) + block
        variables += [line for line in block.splitlines() if re.match(r"^[A-Z_]+=", line)]
        done = subprocess.run(["bash", "-c", script], cwd=work, env=env, capture_output=True, text=True,
                              errors="replace", timeout=120, check=False)
        statuses = STATUS.findall(done.stderr)
        calls = len(re.findall(r"(?m)^\s*curl\b|\|\s*curl\b|\$\(curl\b", block))
        assert done.returncode == want_exit, (block, done.returncode, done.stdout[-2000:], done.stderr[-2000:])
        assert len(statuses) >= calls, (block, statuses, done.stderr[-2000:])
        for code in statuses:
            ok = code == want_http if want_http else code.startswith("2")
            assert ok, (block, code, done.stdout[-2000:])

    # What the session made is what the service now holds.
    with httpx.Client(base_url=server.url, timeout=10) as api:
        assert [layout["name"] for layout in api.get("/layouts").json()][:1] == ["small"]
        fleets = {f["id"]: f for f in api.get("/fleets").json()}
        assert fleets[1]["planner"] == "baseline" and fleets[2]["planner"] == "qtable"
        assert api.get("/tasks/1").json()["fleet_id"] == 1
        assert api.get("/tasks/2").json()["status"] == "cancelled"
        assert fleets[2]["status"] == "running"
