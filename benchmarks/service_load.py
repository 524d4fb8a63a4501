"""A bounded load on loopback: POST /tasks and GET /tasks/{id} against the service in a uvicorn subprocess.

    .venv/bin/python benchmarks/service_load.py [--clients 20] [--requests 5000] [--databases sqlite,postgresql]
    .venv/bin/python benchmarks/service_load.py --database-url postgresql+psycopg://...   # an existing, empty database

For each database (by default a temporary SQLite file, then a throwaway
PostgreSQL cluster started here, as the API tests do), starts the service on
a free 127.0.0.1 port, uploads a tiny policy, creates one fleet (ticking at
10 Hz while the load runs, so dispatch writes compete with the API the way
they do in use), then `--clients` concurrent httpx.AsyncClient loops send
`--requests` requests in total: each POSTs a task and GETs it back. Right
before it, the same number of requests hits a bare FastAPI app with one
trivial endpoint in its own uvicorn subprocess: the ceiling that the
framework and server alone allow on this machine at that moment. Prints
requests/s, p50/p99 latency (all requests, and POST /tasks alone), the
server process's CPU time per request (less its CPU time when idle, measured
for 3 s first), the ratios to the bare app, and the
fleet's tick rate during the load. The bare and service loads alternate in
`--rounds` rounds, so that a busy moment of a shared machine falls on both;
CPU per request is the steadiest figure when the machine is shared.
Only loopback traffic; bounded in count, and every phase has a time limit.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from api.server import free_port, start_server_process

BARE_APP = textwrap.dedent(
    """
    import sys
    import uvicorn
    from fastapi import FastAPI

    app = FastAPI()

    @app.get("/healthz")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.post("/echo")
    def echo(body: dict[str, int]) -> dict[str, int]:
        return body

    uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
    """
)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


async def _load(
    url: str, clients: int, requests: int, make_pair: str, fleet_id: int | None, deadline_s: float, posts: list[float] | None = None,
) -> tuple[float, list[float], int]:
    """Run `requests` requests from `clients` workers; returns (seconds, latencies, errors); POST latencies also go to `posts`."""
    latencies: list[float] = []
    posts = posts if posts is not None else []
    errors = 0
    remaining = requests
    lock = asyncio.Lock()
    deadline = time.monotonic() + deadline_s

    async def take(n: int) -> int:
        nonlocal remaining
        async with lock:
            got = min(n, remaining)
            remaining -= got
            return got

    async def worker(i: int) -> None:
        nonlocal errors
        async with httpx.AsyncClient(base_url=url, timeout=30.0, limits=httpx.Limits(max_connections=1)) as http:
            seq = 0
            while time.monotonic() < deadline:
                if make_pair == "tasks":
                    if await take(2) < 2:
                        return
                    t0 = time.perf_counter()
                    r = await http.post("/tasks", json={"fleet_id": fleet_id, "desk": seq % 3, "goal": (seq + i) % 3, "priority": seq % 2})
                    latencies.append(time.perf_counter() - t0)
                    posts.append(latencies[-1])
                    if r.status_code != 201:
                        errors += 1
                        continue
                    t0 = time.perf_counter()
                    g = await http.get(f"/tasks/{r.json()['id']}")
                    latencies.append(time.perf_counter() - t0)
                    errors += g.status_code != 200
                else:
                    if await take(2) < 2:
                        return
                    t0 = time.perf_counter()
                    r = await http.post("/echo", json={"seq": seq})
                    latencies.append(time.perf_counter() - t0)
                    posts.append(latencies[-1])
                    errors += r.status_code != 200
                    t0 = time.perf_counter()
                    g = await http.get("/healthz")
                    latencies.append(time.perf_counter() - t0)
                    errors += g.status_code != 200
                seq += 1

    started = time.perf_counter()
    await asyncio.gather(*(worker(i) for i in range(clients)))
    return time.perf_counter() - started, latencies, errors


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process `pid` (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class _Tally:
    seconds: float = 0.0
    cpu: float = 0.0
    errors: int = 0
    latencies: list[float] = field(default_factory=list)
    posts: list[float] = field(default_factory=list)

    def report(self, name: str) -> float:
        n = len(self.latencies)
        print(f"  {name:<40} {n:>6} req {n / self.seconds:>7.0f} req/s  p50 {1000 * statistics.median(self.latencies):6.1f} ms  "
              f"p99 {1000 * _percentile(self.latencies, 0.99):6.1f} ms | POST p50 {1000 * statistics.median(self.posts):6.1f} ms  "
              f"p99 {1000 * _percentile(self.posts, 0.99):6.1f} ms | server CPU {1000 * self.cpu / n:5.2f} ms/req  errors {self.errors}")
        return n / self.seconds


def _wait_bare(url: str) -> None:
    for _ in range(300):
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.05)
    raise RuntimeError("the bare FastAPI app did not start")


def _run_database(db_url: str, label: str, bare: tuple[str, int], policy_bytes: bytes, args: argparse.Namespace, log: Path) -> None:
    server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=log)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            pid = http.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
            fleet = http.post("/fleets", json={"policy_id": pid, "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()
        print(f"{label}: {args.clients} concurrent clients, {args.requests} requests per target in {args.rounds} alternating rounds, loopback")
        targets = {"bare": (bare[0], bare[1]), "tasks": (server.url, server.process.pid)}
        tallies = {kind: _Tally() for kind in targets}
        ticks = 0
        for kind, (url, _) in targets.items():  # warm-up
            asyncio.run(_load(url, args.clients, min(200, args.requests), kind, fleet["id"], 60))
        idle_rate = {}  # CPU seconds per second without requests (the fleet ticking, the lease supervisor), left out below
        for kind, (_, target_pid) in targets.items():
            cpu0, t0 = _cpu_seconds(target_pid), time.monotonic()
            time.sleep(3.0)
            idle_rate[kind] = (_cpu_seconds(target_pid) - cpu0) / (time.monotonic() - t0)
        per_round = max(2, args.requests // args.rounds)
        for _ in range(args.rounds):
            for kind, (url, target_pid) in targets.items():
                with httpx.Client(base_url=server.url, timeout=30) as http:
                    tick0 = http.get(f"/fleets/{fleet['id']}").json()["tick"]
                tally = tallies[kind]
                cpu0 = _cpu_seconds(target_pid)
                seconds, lat, errors = asyncio.run(_load(url, args.clients, per_round, kind, fleet["id"], args.time_limit, tally.posts))
                tally.cpu += max(0.0, _cpu_seconds(target_pid) - cpu0 - idle_rate[kind] * seconds)
                tally.seconds += seconds
                tally.latencies += lat
                tally.errors += errors
                with httpx.Client(base_url=server.url, timeout=30) as http:
                    detail = http.get(f"/fleets/{fleet['id']}").json()
                if kind == "tasks":
                    ticks += detail["tick"] - tick0
        rate_bare = tallies["bare"].report("bare FastAPI (POST /echo + GET /healthz)")
        rate_service = tallies["tasks"].report("service (POST /tasks + GET /tasks/{id})")
        cpu_ratio = (tallies["bare"].cpu / len(tallies["bare"].latencies)) / (tallies["tasks"].cpu / len(tallies["tasks"].latencies))
        print(f"  service / bare: throughput {rate_service / rate_bare:.2f}x, CPU per request {1 / cpu_ratio:.2f}x (so at most "
              f"{cpu_ratio:.2f}x the bare rate when CPU-bound); the fleet ticked at {ticks / tallies['tasks'].seconds:.1f} ticks/s "
              f"(rate 10) during the service load; tasks now {detail['totals']['tasks']}, collisions {detail['collisions']}")
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--requests", type=int, default=5000, help="total requests per target (half POST, half GET)")
    parser.add_argument("--databases", default="sqlite,postgresql", help="comma-separated: sqlite, postgresql (throwaway cluster)")
    parser.add_argument("--database-url", default=None, help="instead of --databases: one existing, empty database")
    parser.add_argument("--time-limit", type=float, default=300.0, help="seconds per phase at most")
    parser.add_argument("--rounds", type=int, default=5, help="bare and service loads alternate this many times (the machine's noise hits both)")
    args = parser.parse_args(argv)

    from throwaway_pg import throwaway_postgres  # beside this script

    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    print(f"{os.cpu_count()} cores, shared: figures are noisy; compare the two lines of one database, taken one after the other")
    with tempfile.TemporaryDirectory(prefix="warehouse-load-") as tmp:
        bare_port = free_port()
        bare = subprocess.Popen([sys.executable, "-c", BARE_APP, str(bare_port)])
        try:
            bare_url = f"http://127.0.0.1:{bare_port}"
            _wait_bare(bare_url)
            if args.database_url:
                _run_database(args.database_url, args.database_url.split(":")[0], (bare_url, bare.pid), policy.to_bytes(), args, Path(tmp) / "server.log")
                return 0
            for name in [n.strip() for n in args.databases.split(",") if n.strip()]:
                if name == "sqlite":
                    _run_database(f"sqlite:///{tmp}/load.db", "sqlite (WAL, synchronous=NORMAL)", (bare_url, bare.pid), policy.to_bytes(), args,
                                  Path(tmp) / "sqlite.log")
                elif name == "postgresql":
                    with throwaway_postgres() as url:
                        _run_database(url, "postgresql (throwaway cluster, default durability settings)", (bare_url, bare.pid),
                                      policy.to_bytes(),
                                      args, Path(tmp) / "pg.log")
                else:
                    parser.error(f"--databases: unknown database {name!r} (expected sqlite or postgresql)")
        finally:
            bare.terminate()
            bare.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
