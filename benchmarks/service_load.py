"""A bounded load on loopback: POST /tasks and GET /tasks/{id} against the service in a uvicorn subprocess.

    .venv/bin/python benchmarks/service_load.py [--clients 20] [--requests 5000] [--database-url URL]

Starts the service on a temporary SQLite database (or `--database-url`), on
a free 127.0.0.1 port, uploads a tiny policy, creates one fleet (ticking at
10 Hz while the load runs, so dispatch writes compete with the API the way
they do in use), then `--clients` concurrent httpx.AsyncClient loops send
`--requests` requests in total: each POSTs a task and GETs it back. Beside
it, the same number of requests hits a bare FastAPI app with one trivial
endpoint in its own uvicorn subprocess: the ceiling that the framework and
server alone allow on this machine. Prints requests/s and p50/p99 latency.
Only loopback traffic; bounded in count, and every phase has a time limit.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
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


async def _load(url: str, clients: int, requests: int, make_pair: str, fleet_id: int | None, deadline_s: float) -> tuple[float, list[float], int]:
    """Run `requests` requests from `clients` workers; returns (seconds, latencies, errors)."""
    latencies: list[float] = []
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
                    errors += r.status_code != 200
                    t0 = time.perf_counter()
                    g = await http.get("/healthz")
                    latencies.append(time.perf_counter() - t0)
                    errors += g.status_code != 200
                seq += 1

    started = time.perf_counter()
    await asyncio.gather(*(worker(i) for i in range(clients)))
    return time.perf_counter() - started, latencies, errors


def _report(name: str, seconds: float, latencies: list[float], errors: int) -> None:
    n = len(latencies)
    print(f"{name:<34} {n:>6} req  {n / seconds:>8.0f} req/s  p50 {1000 * statistics.median(latencies):7.2f} ms  "
          f"p99 {1000 * _percentile(latencies, 0.99):7.2f} ms  errors {errors}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--requests", type=int, default=5000, help="total requests per target (half POST, half GET)")
    parser.add_argument("--database-url", default=None)
    parser.add_argument("--time-limit", type=float, default=300.0, help="seconds per phase at most")
    args = parser.parse_args(argv)

    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    with tempfile.TemporaryDirectory(prefix="warehouse-load-") as tmp:
        db_url = args.database_url or f"sqlite:///{tmp}/load.db"
        bare_port = free_port()
        bare = subprocess.Popen([sys.executable, "-c", BARE_APP, str(bare_port)])
        server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=Path(tmp) / "server.log")
        try:
            bare_url = f"http://127.0.0.1:{bare_port}"
            for _ in range(300):
                try:
                    if httpx.get(f"{bare_url}/healthz", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.05)
            with httpx.Client(base_url=server.url, timeout=30) as http:
                pid = http.post("/policies", files={"file": ("p.npz", policy.to_bytes())}).json()["id"]
                fleet = http.post("/fleets", json={"policy_id": pid, "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()
            print(f"database {db_url.split(':')[0]}, {args.clients} concurrent clients, {args.requests} requests per target, loopback")
            for name, url, kind in (("bare FastAPI (POST /echo + GET /healthz)", bare_url, "bare"),
                                    ("service (POST /tasks + GET /tasks/{id})", server.url, "tasks")):
                asyncio.run(_load(url, args.clients, min(200, args.requests), kind, fleet["id"], 60))  # warm-up
                seconds, lat, errors = asyncio.run(_load(url, args.clients, args.requests, kind, fleet["id"], args.time_limit))
                _report(name, seconds, lat, errors)
            with httpx.Client(base_url=server.url, timeout=30) as http:
                detail = http.get(f"/fleets/{fleet['id']}").json()
            print(f"fleet during the load: tick {detail['tick']}, tasks {detail['totals']['tasks']}, collisions {detail['collisions']}")
        finally:
            server.stop()
            bare.terminate()
            bare.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
