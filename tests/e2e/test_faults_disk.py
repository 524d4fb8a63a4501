"""SQLite on a small volume (a 4 MB tmpfs mounted here): the write-ahead log stays bounded under load; on a
full disk writes answer 503 saying so while reads keep working, and writes are acknowledged again once
space returns, with nothing acknowledged lost; a restart on a full disk ends in one line naming the disk
and the database file. Skipped, with the reason, where this process may not mount a tmpfs.
"""

from __future__ import annotations

import contextlib
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from api.server import start_server_process

SIZE = "4m"


@pytest.fixture
def volume(tmp_path: Path) -> Iterator[Path]:
    mount = tmp_path / "vol"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(mount)], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a {SIZE} tmpfs here (needs root or CAP_SYS_ADMIN): {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True, check=False)


def _fill(directory: Path) -> Path:
    """Write a file until the disk is full; returns it."""
    filler = directory / "filler"
    with open(filler, "ab", buffering=0) as f:
        for size in (65536, 4096, 512, 1):
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * size)
    return filler


def _post(client: httpx.Client, fleet_id: int, key: str) -> httpx.Response:
    return client.post("/tasks", json={"fleet_id": fleet_id, "desk": 0, "goal": 0}, headers={"Idempotency-Key": key})


def test_a_full_disk_refuses_writes_keeps_reads_and_recovers(volume: Path, trained_policy_file: Path, tmp_path: Path) -> None:
    db = volume / "warehouse.db"
    env = {"WAREHOUSE_TICK_RATE_HZ": "20", "WAREHOUSE_LOG_LEVEL": "warning", "WAREHOUSE_SQLITE_CHECKPOINT_SECONDS": "1"}
    server = start_server_process(f"sqlite:///{db}", env=env, log_path=tmp_path / "server.log")
    acknowledged: dict[str, int] = {}
    try:
        with httpx.Client(base_url=server.url, timeout=30) as client:
            policy = client.post("/policies", files={"file": ("p.npz", trained_policy_file.read_bytes())}).json()
            fleet = client.post("/fleets", json={"policy_id": policy["id"], "robots": 2, "humans": 0}).json()
            wal = Path(f"{db}-wal")
            largest_wal = 0
            for i in range(300):  # load: the log is checkpointed long before it could fill the volume
                r = _post(client, fleet["id"], f"k{i}")
                assert r.status_code == 201, r.text
                acknowledged[f"k{i}"] = r.json()["id"]
                largest_wal = max(largest_wal, wal.stat().st_size if wal.exists() else 0)
            assert largest_wal < 1536 * 1024, largest_wal

            filler = _fill(volume)
            statuses: dict[int, int] = {}
            full_detail = None
            for i in range(300, 360):
                r = _post(client, fleet["id"], f"k{i}")
                statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
                if r.status_code == 201:
                    acknowledged[f"k{i}"] = r.json()["id"]
                elif r.status_code == 503:
                    assert r.headers["Retry-After"] == "1"
                    full_detail = r.json()["detail"]
            assert set(statuses) <= {201, 503} and statuses.get(503), statuses
            assert full_detail is not None and "disk holding the database is full" in full_detail
            some = next(iter(acknowledged.values()))
            assert client.get(f"/tasks/{some}").status_code == 200  # reads keep working
            assert client.get(f"/fleets/{fleet['id']}").status_code == 200

            filler.unlink()
            deadline = time.monotonic() + 20
            while True:  # the same keys again: each is stored once
                r = _post(client, fleet["id"], "after")
                if r.status_code in (200, 201):
                    acknowledged["after"] = r.json()["id"]
                    break
                assert r.status_code == 503 and time.monotonic() < deadline, r.text
                time.sleep(0.2)
            for key, task_id in list(acknowledged.items()):  # nothing acknowledged lost, nothing stored twice
                again = _post(client, fleet["id"], key)
                assert again.status_code == 200 and again.json()["id"] == task_id, (key, again.text)
            tick = client.get(f"/fleets/{fleet['id']}").json()["tick"]
            time.sleep(1.0)
            assert client.get(f"/fleets/{fleet['id']}").json()["tick"] > tick  # the fleet runs again
        log = server.log_text()
        assert "Traceback" not in log, log[-3000:]
        assert log.count("database outage started: disk full") <= 2, log[-3000:]
    finally:
        server.stop()

    _fill(volume)
    with pytest.raises(RuntimeError) as failed:
        start_server_process(f"sqlite:///{db}", env=env, log_path=tmp_path / "restart.log", timeout=30)
    text = (tmp_path / "restart.log").read_text()
    assert "Traceback" not in text, text[-3000:]
    last = text.strip().splitlines()[-1]
    assert f"the disk holding the database file {db} is full" in last and str(volume) in last, last
    assert "exited with code 1" in str(failed.value)
