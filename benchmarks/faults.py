"""The fault suite: the service under load while its database, process, disk or clients misbehave.

    .venv/bin/python -m benchmarks.faults [--scenarios all|NAME,...] [--clients 4] [--rate 5] [--outage-seconds 10]
                                          [--quick] [--out docs/results/faults]

Each scenario starts the service (`python -m api`, a uvicorn subprocess on a free loopback port) on its
database (a temporary SQLite file, or a throwaway PostgreSQL cluster started here), uploads a small
trained policy and starts a fleet; `--clients` threads each post `--rate` tasks a second with an
Idempotency-Key of their own, retrying a task (same key, same body) after a 503/429 (Retry-After) or a
lost connection until it is acknowledged. Meanwhile the fault:

    pg_restart_fast, pg_restart_immediate   PostgreSQL stopped (pg_ctl -m fast / -m immediate) and started again
    pg_outage                               PostgreSQL stopped for --outage-seconds, then started
    sqlite_sigkill                          the service SIGKILLed --kills times (3), restarted on the same port each time
    sqlite_full_disk                        SQLite on a 16 MB tmpfs filled up for --outage-seconds, then freed
                                            (skipped, with the reason, where mounting a tmpfs is not allowed)
    slow_clients                            40 slowloris heads and 10 bodies at a byte a second, for --outage-seconds
    owner_sigstop                           two services on one PostgreSQL, the clients posting to both; the one that
                                            runs the fleet SIGSTOPped for --outage-seconds: the other takes it over
    owner_sigstop_in_transaction            the same, the owner frozen inside its fleet write (the fleet row locked);
                                            then the new owner frozen inside a task insert (an Idempotency-Key row
                                            written, uncommitted): the clients' retries of that key on the other
                                            process meet the lock (test-only pause points, api.db.PAUSE_POINTS)
    sqlite_small_disk                       SQLite on a 3 MB tmpfs under the load for --small-disk-seconds (60):
                                            the write-ahead log stays bounded and the fleet keeps ticking

Then the load stops and every acknowledged task is waited for (up to 90 s). Printed and written to
OUT/faults.csv per scenario: tasks acknowledged, completed, lost (acknowledged, then not found),
duplicated (more tasks stored than keys sent), answers 500 or above other than 503, each non-2xx status
seen (and connection errors) with its count and the time between its first and last sighting, and the
recovery time (end of the fault to the first acknowledged task after it). OUT/manifest.json records the
command, the commit and the machine; OUT/README.md is the table, generated from the CSV (`--table-only`
generates it again from an existing OUT/faults.csv without running anything). Only loopback traffic; every phase has a time limit.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import glob
import json
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import httpx

from api.server import ServerProcess, free_port, start_server_process

SCENARIOS = ("pg_restart_fast", "pg_restart_immediate", "pg_outage", "sqlite_sigkill", "sqlite_full_disk", "slow_clients",
             "owner_sigstop", "owner_sigstop_in_transaction", "sqlite_small_disk")
QUICK = ("sqlite_sigkill", "slow_clients")
"""The subset `--quick` runs (no PostgreSQL, no mount; a small volume under load is tests/e2e/test_faults_disk.py's)."""
COLUMNS = ["scenario", "database", "acknowledged", "completed", "lost", "duplicated", "server_errors", "statuses",
           "recovery_seconds", "takeover_seconds", "fault_seconds", "note"]
SCHEDULE, QUICK_SCHEDULE = (100, 100, 100, 300), (5, 5, 5, 5)
"""Training episodes of the policy the fleets run (`--quick`: a tiny one; robots without progress take shortest-path steps)."""


# ---------------------------------------------------------------- PostgreSQL that can be stopped
def _pg_bin(name: str) -> str:
    found = shutil.which(name) or next(iter(sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True)), None)
    if found is None:
        raise SystemExit(f"PostgreSQL server binary {name!r} not found (install postgresql, or `make postgres`)")
    return found


@dataclass
class Cluster:
    data: str
    port: int
    prefix: list[str]

    @property
    def url(self) -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/faults"

    def _ctl(self, *args: str) -> None:
        subprocess.run([*self.prefix, _pg_bin("pg_ctl"), "-D", self.data, *args], check=True, capture_output=True, timeout=120)

    def start(self) -> None:
        opts = f"-p {self.port} -k {self.data} -c listen_addresses=127.0.0.1 -c max_connections=200"
        self._ctl("-o", opts, "-l", f"{self.data}/server.log", "-w", "start")

    def stop(self, mode: str = "fast") -> None:
        self._ctl("-m", mode, "-w", "stop")


@contextlib.contextmanager
def postgres_cluster() -> Iterator[Cluster]:
    root = os.geteuid() == 0
    data = tempfile.mkdtemp(prefix="warehouse-faults-pg-")
    if root:
        shutil.chown(data, "postgres", "postgres")
    prefix = ["runuser", "-u", "postgres", "--"] if root else []
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    subprocess.run([*prefix, _pg_bin("initdb"), "-D", data, "-U", "postgres", "--auth=trust", "-E", "UTF8"], check=True, capture_output=True)
    cluster = Cluster(data, port, prefix)
    cluster.start()
    try:
        import psycopg

        with psycopg.connect(f"postgresql://postgres@127.0.0.1:{port}/postgres", autocommit=True) as conn:
            conn.execute("CREATE DATABASE faults")
        yield cluster
    finally:
        subprocess.run([*prefix, _pg_bin("pg_ctl"), "-D", data, "-m", "immediate", "-w", "stop"], check=False, capture_output=True)
        shutil.rmtree(data, ignore_errors=True)


# ---------------------------------------------------------------- the load
@dataclass
class Observations:
    """What the clients saw: each answer's status (0: no answer) and when, and the acknowledged tasks."""

    answers: list[tuple[float, int]] = field(default_factory=list)
    acknowledged: dict[str, int] = field(default_factory=dict)
    keys_sent: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)


class Load:
    """`clients` threads posting tasks; with several `urls` (services behind a load balancer) client i posts to
    url i first and retries on the next one after a lost connection or a timeout."""

    def __init__(self, urls: list[str], fleet_id: int, clients: int, rate: float, prefix: str, timeout: float = 10.0) -> None:
        self.urls, self.fleet_id, self.rate, self.prefix, self.timeout = urls, fleet_id, rate, prefix, timeout
        self.seen = Observations()
        self.stopping = threading.Event()
        self.threads = [threading.Thread(target=self._client, args=(i,), daemon=True) for i in range(clients)]

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def stop(self) -> None:
        self.stopping.set()
        for t in self.threads:
            t.join(90)

    def _client(self, index: int) -> None:
        n, at = 0, index % len(self.urls)
        with httpx.Client(timeout=self.timeout) as client:
            while not self.stopping.is_set():
                key = f"{self.prefix}-{index}-{n}"
                n += 1
                with self.seen.lock:
                    self.seen.keys_sent += 1
                body = {"fleet_id": self.fleet_id, "desk": n % 2, "goal": (n + index) % 2}
                give_up = time.monotonic() + 60
                while time.monotonic() < give_up:  # the same key and body until acknowledged
                    try:
                        r = client.post(f"{self.urls[at]}/tasks", json=body, headers={"Idempotency-Key": key})
                        status, wait = r.status_code, float(r.headers.get("Retry-After", "0.2"))
                    except httpx.HTTPError:
                        status, wait = 0, 0.2
                        at = (at + 1) % len(self.urls)
                    with self.seen.lock:
                        self.seen.answers.append((time.monotonic(), status))
                        if status in (200, 201):
                            self.seen.acknowledged[key] = r.json()["id"]
                    if status in (200, 201) or 400 <= status < 500 and status not in (408, 429):
                        break
                    time.sleep(min(wait, 1.0))
                self.stopping.wait(1.0 / self.rate)


# ---------------------------------------------------------------- a running service that faults may restart
@dataclass
class Service:
    db_url: str
    log_dir: Path
    env: dict[str, str]
    port: int = field(default_factory=free_port)
    process: ServerProcess | None = None
    starts: int = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.process = start_server_process(self.db_url, port=self.port, env=self.env, log_path=self.log_dir / f"server-{self.starts}.log",
                                            timeout=90)
        self.starts += 1

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()

    def log_text(self) -> str:
        return "".join(p.read_text(errors="replace") for p in sorted(self.log_dir.glob("server-*.log")))


def _setup_fleet(url: str, policy: bytes) -> int:
    with httpx.Client(base_url=url, timeout=30) as client:
        p = client.post("/policies", files={"file": ("policy.npz", policy)})
        p.raise_for_status()
        f = client.post("/fleets", json={"policy_id": p.json()["id"], "robots": 2, "humans": 0})
        if f.status_code != 201:
            raise SystemExit(f"POST /fleets answered {f.status_code}: {f.text}")
        fleet_id: int = f.json()["id"]
        return fleet_id


def _drain(url: str, seen: Observations, fleet_id: int, timeout: float) -> tuple[int, int, int]:
    """(completed, lost, stored) once every acknowledged task has finished, or at `timeout`."""
    deadline = time.monotonic() + timeout
    ids = set(seen.acknowledged.values())
    with httpx.Client(base_url=url, timeout=10) as client:
        while True:
            statuses: dict[int, str] = {}
            cursor: str | None = None
            while True:
                params: dict[str, str | int] = {"fleet_id": fleet_id, "limit": 500}
                if cursor:
                    params["cursor"] = cursor
                try:
                    page = client.get("/tasks", params=params).json()
                except (httpx.HTTPError, ValueError):
                    page = {"items": [], "next_cursor": None}
                statuses.update({t["id"]: t["status"] for t in page.get("items", [])})
                cursor = page.get("next_cursor")
                if not cursor:
                    break
            completed = sum(1 for i in ids if statuses.get(i) == "completed")
            lost = sum(1 for i in ids if i not in statuses)
            if completed + lost == len(ids) or time.monotonic() > deadline:
                return completed, lost, len(statuses)
            time.sleep(1.0)


def _statuses(seen: Observations, after: float) -> tuple[str, int]:
    """'503: 12 over 3.1 s; no answer: 4 over 1.2 s' for the non-2xx answers, and the count of other 5xx."""
    spans: dict[int, list[float]] = {}
    for at, status in seen.answers:
        if not 200 <= status < 300 and at >= after:
            spans.setdefault(status, []).append(at)
    parts = [f"{'no answer' if s == 0 else s}: {len(t)} over {max(t) - min(t):.1f} s" for s, t in sorted(spans.items())]
    errors = sum(len(t) for s, t in spans.items() if s >= 500 and s != 503)
    return "; ".join(parts) or "only 2xx", errors


def _recovery(seen: Observations, fault_end: float) -> float | None:
    later = [at for at, status in seen.answers if at >= fault_end and status in (200, 201)]
    return round(min(later) - fault_end, 2) if later else None


# ---------------------------------------------------------------- the faults
def _slow_clients(url: str, seconds: float) -> None:
    parts = urlsplit(url)
    socks: list[socket.socket] = []
    body = b'{"fleet_id": 1, "desk": 0, "goal": 0}'
    for i in range(50):
        with contextlib.suppress(OSError):
            s = socket.create_connection((parts.hostname, parts.port), timeout=5)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n" if i < 40 else
                      b"POST /tasks HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: "
                      + str(len(body)).encode() + b"\r\n\r\n")
            s.setblocking(False)
            socks.append(s)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for s in socks:
            with contextlib.suppress(OSError):
                s.send(b"X-Slow: 1\r\n" if s.fileno() % 5 else b"{")
        time.sleep(1.0)
    for s in socks:
        s.close()


def _fill(directory: Path) -> Path:
    filler = directory / "filler"
    with open(filler, "ab", buffering=0) as f:
        for size in (65536, 4096, 512, 1):
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * size)
    return filler


def _mount_tmpfs(mount: Path, size: str) -> str | None:
    """Mount a tmpfs of `size` on `mount`; the reason when that is not allowed here."""
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)], capture_output=True, text=True, check=False)
    return None if done.returncode == 0 else f"skipped: cannot mount a tmpfs here ({done.stderr.strip()})"


def _tick(url: str, fleet_id: int) -> int | None:
    try:
        tick: int = httpx.get(f"{url}/fleets/{fleet_id}", timeout=10).json()["tick"]
    except (httpx.HTTPError, ValueError, KeyError):
        return None
    return tick


def _wait_for(predicate: Callable[[], object], timeout: float, what: str) -> float:
    """Seconds until `predicate()` holds (polled every 50 ms); SystemExit naming `what` after `timeout`."""
    started = time.monotonic()
    while not predicate():
        if time.monotonic() - started > timeout:
            raise SystemExit(f"fault suite: {what} did not happen within {timeout:.0f} s")
        time.sleep(0.05)
    return time.monotonic() - started


class _WalWatch(threading.Thread):
    """Samples the size of SQLite's write-ahead log every 50 ms; `largest` is the largest seen."""

    def __init__(self, wal: Path) -> None:
        super().__init__(daemon=True)
        self.wal, self.largest, self.stopping = wal, 0, threading.Event()

    def run(self) -> None:
        while not self.stopping.wait(0.05):
            with contextlib.suppress(OSError):
                self.largest = max(self.largest, self.wal.stat().st_size)


def _frozen(pid: int) -> bool:
    """The process is stopped (SIGSTOP): state T in /proc."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "T"
    except OSError:
        return False


def run_owner_scenario(name: str, policy: bytes, args: argparse.Namespace, work: Path) -> dict[str, object]:
    """owner_sigstop and owner_sigstop_in_transaction: two services on one PostgreSQL, the fleet's owner frozen."""
    env = {"WAREHOUSE_TICK_RATE_HZ": str(args.tick_rate), "WAREHOUSE_LOG_LEVEL": "warning", "WAREHOUSE_LEASE_SECONDS": "2"}
    note = ""
    with contextlib.ExitStack() as stack:
        cluster = stack.enter_context(postgres_cluster())
        pauses = {n: work / name / f"pause-{n}" for n in "ab"}
        services = {}
        for n in "ab":
            (work / name / n).mkdir(parents=True)
            services[n] = Service(cluster.url, work / name / n, {**env, "WAREHOUSE_TEST_PAUSE_FILE": str(pauses[n])})
            services[n].start()
            stack.callback(services[n].stop)
            stack.callback(_resume, services[n])
        a, b = services["a"], services["b"]
        fleet_id = _setup_fleet(a.url, policy)
        warm = _setup_fleet(b.url, policy)  # a fleet of B's own: both processes load the planner's kernels before the fault
        for url, fid in ((a.url, fleet_id), (b.url, warm)):
            _wait_for(lambda url=url, fid=fid: (_tick(url, fid) or 0) > 0, 180, f"fleet {fid} ticking")  # type: ignore[misc]

        def owner() -> str | None:
            import psycopg

            with psycopg.connect(cluster.url.replace("postgresql+psycopg://", "postgresql://"), autocommit=True) as conn:
                row = conn.execute("SELECT owner FROM fleets WHERE id = %s", (fleet_id,)).fetchone()
            return row[0] if row is not None else None

        load = Load([a.url, b.url], fleet_id, args.clients, args.rate, name, timeout=3.0)
        load.start()
        time.sleep(args.warmup)
        freezes = [("a", None)] if name == "owner_sigstop" else [("a", "fleet_write"), ("b", "task_insert")]
        takeovers: list[float] = []
        fault_start = time.monotonic()
        for victim, point in freezes:
            service = services[victim]
            assert service.process is not None
            pid, before = service.process.process.pid, owner()
            if point is None:
                os.kill(pid, signal.SIGSTOP)
            else:
                pauses[victim].write_text(point)
                _wait_for(lambda pid=pid: _frozen(pid), 60, f"service {victim} stopping at its pause point {point}")  # type: ignore[misc]
            frozen_at = time.monotonic()
            takeovers.append(_wait_for(lambda before=before: owner() not in (before, None), 60, "the takeover"))  # type: ignore[misc]
            time.sleep(max(0.0, frozen_at + args.outage_seconds - time.monotonic()))
            taken_by = owner()
            os.kill(pid, signal.SIGCONT)
            time.sleep(3.0)  # the woken process's late writes are refused: the fleet stays with the new owner
            if owner() != taken_by:
                note = f"the fleet went back to the woken process after freeze {len(takeovers)}"
        fault_end = time.monotonic()
        ticks_before = _tick(b.url, fleet_id) or 0
        time.sleep(args.after)
        load.stop()
        completed, lost, stored = _drain(b.url, load.seen, fleet_id, 90.0)
        if (_tick(b.url, fleet_id) or 0) <= ticks_before:
            note = note or "the fleet did not tick after the faults"
        statuses, server_errors = _statuses(load.seen, 0.0)
        if any("Traceback" in s.log_text() for s in services.values()):
            note = note or "tracebacks in the service log"
    return {
        "scenario": name, "database": "postgresql", "acknowledged": len(load.seen.acknowledged), "completed": completed, "lost": lost,
        "duplicated": max(0, stored - load.seen.keys_sent), "server_errors": server_errors, "statuses": statuses,
        "recovery_seconds": _recovery(load.seen, fault_end), "takeover_seconds": "; ".join(f"{t:.1f}" for t in takeovers),
        "fault_seconds": round(fault_end - fault_start, 1), "note": note,
    }


def _resume(service: Service) -> None:
    """SIGCONT, so that a service left stopped by a failed scenario can be stopped."""
    if service.process is not None and service.process.process.poll() is None:
        os.kill(service.process.process.pid, signal.SIGCONT)


def run_scenario(name: str, policy: bytes, args: argparse.Namespace, work: Path) -> dict[str, object]:
    if name.startswith("owner_"):
        return run_owner_scenario(name, policy, args, work)
    env = {"WAREHOUSE_TICK_RATE_HZ": str(args.tick_rate), "WAREHOUSE_LOG_LEVEL": "warning", "WAREHOUSE_LEASE_SECONDS": "2"}
    log_dir = work / name
    log_dir.mkdir(parents=True)
    note = ""
    with contextlib.ExitStack() as stack:
        cluster: Cluster | None = None
        mount: Path | None = None
        if name.startswith("pg_"):
            cluster = stack.enter_context(postgres_cluster())
            db_url, database = cluster.url, "postgresql"
        elif name in ("sqlite_full_disk", "sqlite_small_disk"):
            mount = work / f"volume-{name}"
            refused = _mount_tmpfs(mount, "16m" if name == "sqlite_full_disk" else "3m")
            if refused is not None:
                return {"scenario": name, "database": "sqlite", "note": refused}
            stack.callback(lambda: subprocess.run(["umount", "-l", str(mount)], capture_output=True, check=False))
            db_url, database = f"sqlite:///{mount}/warehouse.db", "sqlite"
        else:
            db_url, database = f"sqlite:///{work}/{name}.db", "sqlite"
        service = Service(db_url, log_dir, env)
        service.start()
        stack.callback(service.stop)
        fleet_id = _setup_fleet(service.url, policy)
        load = Load([service.url], fleet_id, args.clients, args.rate, name)
        load.start()
        time.sleep(args.warmup)
        fault_start = time.monotonic()
        if cluster is not None:
            if name == "pg_outage":
                cluster.stop("fast")
                time.sleep(args.outage_seconds)
            else:
                cluster.stop(name.removeprefix("pg_restart_"))
            cluster.start()
        elif name == "sqlite_sigkill":
            for _ in range(args.kills):
                assert service.process is not None
                service.process.kill()
                service.start()
                time.sleep(1.0)
        elif name == "sqlite_full_disk":
            assert mount is not None
            filler = _fill(mount)
            time.sleep(args.outage_seconds)
            filler.unlink()
        elif name == "slow_clients":
            _slow_clients(service.url, args.outage_seconds)
        elif name == "sqlite_small_disk":
            assert mount is not None
            watch = _WalWatch(mount / "warehouse.db-wal")
            watch.start()
            first = _tick(service.url, fleet_id)
            time.sleep(args.small_disk_seconds)
            last = _tick(service.url, fleet_id)
            watch.stopping.set()
            watch.join()
            used = shutil.disk_usage(mount)
            note = (f"largest WAL {watch.largest / 1024:.0f} KiB; fleet tick {first} to {last}; "
                    f"{used.used / 2**20:.1f} of {used.total / 2**20:.1f} MiB used at the end")
        fault_end = time.monotonic()
        time.sleep(args.after)
        load.stop()
        completed, lost, stored = _drain(service.url, load.seen, fleet_id, 90.0)
        statuses, server_errors = _statuses(load.seen, 0.0)
        if "Traceback" in service.log_text():
            note = "; ".join(n for n in (note, "tracebacks in the service log") if n)
    return {
        "scenario": name, "database": database, "acknowledged": len(load.seen.acknowledged), "completed": completed, "lost": lost,
        "duplicated": max(0, stored - load.seen.keys_sent), "server_errors": server_errors, "statuses": statuses,
        "recovery_seconds": _recovery(load.seen, fault_end), "takeover_seconds": "", "fault_seconds": round(fault_end - fault_start, 1),
        "note": note,
    }


def _policy(schedule: tuple[int, ...]) -> bytes:
    from curricula.train import train_policy

    policy, _ = train_policy(strategy="tl-cl", episodes=schedule, seed=0)
    data: bytes = policy.to_bytes()
    return data


def write_table(out: Path) -> None:
    """OUT/README.md: the rows of OUT/faults.csv as a Markdown table, with the command from OUT/manifest.json."""
    rows = list(csv.DictReader((out / "faults.csv").read_text().splitlines()))
    manifest = json.loads((out / "manifest.json").read_text()) if (out / "manifest.json").exists() else {}
    lines = ["# Fault suite", "", "Generated by `python -m benchmarks.faults --table-only` from `faults.csv` "
             f"(written by `{manifest.get('command', 'python -m benchmarks.faults')}` at commit {manifest.get('commit')}, "
             f"{manifest.get('clients')} clients at {manifest.get('rate')} tasks/s each). See `benchmarks/faults.py` for the scenarios.", "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(row.get(c, "") for c in COLUMNS) + " |" for row in rows]
    (out / "README.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.faults", description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--scenarios", default="all", help=f"all, or a comma-separated subset of {', '.join(SCENARIOS)}")
    parser.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}, with short phases and one SIGKILL")
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--rate", type=float, default=1.0, help="tasks a second each client posts")
    parser.add_argument("--outage-seconds", type=float, default=10.0)
    parser.add_argument("--tick-rate", type=float, default=50.0, help="the fleet's ticks a second")
    parser.add_argument("--kills", type=int, default=3, help="SIGKILLs of sqlite_sigkill")
    parser.add_argument("--small-disk-seconds", type=float, default=60.0, help="seconds of load on the 3 MB volume of sqlite_small_disk")
    parser.add_argument("--warmup", type=float, default=3.0)
    parser.add_argument("--after", type=float, default=5.0, help="seconds of load after the fault")
    parser.add_argument("--out", type=Path, default=Path("docs/results/faults"))
    parser.add_argument("--table-only", action="store_true", help="only generate OUT/README.md again from OUT/faults.csv")
    args = parser.parse_args(argv)
    load_start = os.getloadavg()[0]
    if args.table_only:
        if not (args.out / "faults.csv").exists():
            parser.error(f"--table-only: {args.out / 'faults.csv'} does not exist (run the suite first)")
        write_table(args.out)
        return 0
    if args.quick:
        names = list(QUICK)
        args.outage_seconds, args.warmup, args.after, args.clients, args.kills = min(args.outage_seconds, 3.0), 1.0, 2.0, min(args.clients, 2), 1
        args.rate = min(args.rate, 2.0)
    else:
        names = list(SCENARIOS) if args.scenarios == "all" else [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        parser.error(f"--scenarios: unknown scenario {unknown[0]!r} (expected {', '.join(SCENARIOS)})")
    if args.clients < 1 or args.kills < 1 or args.rate <= 0 or args.outage_seconds <= 0 or args.small_disk_seconds <= 0:
        parser.error("--clients and --kills must be at least 1, --rate, --outage-seconds and --small-disk-seconds more than 0")
    policy = _policy(QUICK_SCHEDULE if args.quick else SCHEDULE)
    rows = []
    with tempfile.TemporaryDirectory(prefix="warehouse-faults-") as tmp:
        for name in names:
            row = run_scenario(name, policy, args, Path(tmp))
            rows.append(row)
            print(" ".join(f"{k}={row.get(k, '')}" for k in COLUMNS), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "faults.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in COLUMNS})
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False).stdout.strip() or None
    manifest = {"command": " ".join(["python -m benchmarks.faults", *(argv if argv is not None else sys.argv[1:])]), "commit": commit,
                "python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(), "scenarios": names,
                "clients": args.clients, "rate": args.rate, "outage_seconds": args.outage_seconds, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "date": time.strftime("%Y-%m-%d", time.gmtime()), "load": f"{load_start:.2f}-{os.getloadavg()[0]:.2f}"}
    (args.out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    write_table(args.out)
    bad = [r for r in rows if r.get("lost") or r.get("duplicated") or r.get("server_errors")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

