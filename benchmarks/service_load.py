"""A bounded load on loopback: POST /tasks and GET /tasks/{id} against the service in a uvicorn subprocess.

    .venv/bin/python -m benchmarks.service_load [--clients 20] [--requests 5000] [--rounds 5] [--databases sqlite,postgresql] [--client raw|httpx]
    .venv/bin/python -m benchmarks.service_load --database-url postgresql+psycopg://...   # an existing, empty database

For each database (by default a temporary SQLite file, then a throwaway
PostgreSQL cluster started here, as the API tests do), starts the service on
a free 127.0.0.1 port, uploads a tiny policy, creates one fleet (ticking at
10 Hz while the load runs, so dispatch writes compete with the API the way
they do in use), then `--clients` concurrent keep-alive connections send `--requests`
requests in total: each POSTs a task and GETs it back. The client is a lean
HTTP/1.1 loop on asyncio streams (`--client httpx` uses httpx.AsyncClient,
which costs about twice the bare server's CPU per request: on a small
machine the load generator then takes most of the CPU the servers need). Right
before it, the same number of requests hits a bare FastAPI app with one
trivial endpoint in its own uvicorn subprocess: the ceiling that the
framework and server alone allow on this machine at that moment. Prints
requests/s, p50/p99 latency (all requests, and POST /tasks alone), the
server process's CPU time per request (less its CPU time when idle, measured
for 3 s first) beside the client's, the ratios to the bare app, and the
fleet's tick rate during the load. The bare and service loads alternate in
`--rounds` rounds, so that a busy moment of a shared machine falls on both;
CPU per request is the steadiest figure when the machine is shared.
Only loopback traffic; bounded in count, and every phase has a time limit.
One CSV row per database and target (``--csv``, the manifest beside it).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import httpx

from api.server import free_port, start_server_process
from benchmarks.harness import Session
from benchmarks.harness import parser as make_parser

BARE_APP = textwrap.dedent(
    """
    import sys
    import uvicorn
    from fastapi import FastAPI

    from api.http_protocol import bounded_http_protocol

    app = FastAPI()

    @app.get("/healthz")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.post("/echo")
    def echo(body: dict[str, int]) -> dict[str, int]:
        return body

    # The same HTTP protocol (httptools, bounded heads) as `warehouse serve`, so that the ratio compares apps, not parsers.
    uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning", http=bounded_http_protocol(16 * 1024))
    """
)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))
    return ordered[k]


class RawConnection:
    """One keep-alive HTTP/1.1 connection over asyncio streams, for JSON requests and answers.

    The load generator shares the machine with the servers it measures: httpx costs about twice a
    bare FastAPI server's CPU per request, so with it the client, not the servers, takes most of the
    CPU. This costs a fraction of that. Answers must carry a Content-Length (every answer here does).
    """

    def __init__(self, url: str) -> None:
        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self._host_header = f"Host: {self.host}:{self.port}\r\n".encode()
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def __aenter__(self) -> RawConnection:
        self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        return self

    async def __aexit__(self, *_exc: object) -> None:
        if self._writer is not None:
            self._writer.close()
            with contextlib.suppress(OSError):
                await self._writer.wait_closed()

    async def request(self, method: str, path: str, body: bytes | None = None) -> tuple[int, bytes]:
        assert self._reader is not None and self._writer is not None
        head = f"{method} {path} HTTP/1.1\r\n".encode() + self._host_header
        if body is not None:
            head += b"Content-Type: application/json\r\nContent-Length: " + str(len(body)).encode() + b"\r\n"
        self._writer.write(head + b"\r\n" + (body or b""))
        header = await self._reader.readuntil(b"\r\n\r\n")
        status, length = int(header[9:12]), None
        for line in header.split(b"\r\n")[1:]:
            name, _, value = line.partition(b":")
            name = name.strip().lower()
            if name == b"content-length":
                length = int(value)
            elif name == b"transfer-encoding":
                raise RuntimeError(f"{method} {path}: a chunked answer (this client reads Content-Length bodies only)")
        if length is None:
            raise RuntimeError(f"{method} {path}: an answer without Content-Length")
        return status, await self._reader.readexactly(length)


class HttpxConnection:
    """The same requests through httpx.AsyncClient (`--client httpx`): what a Python client costs."""

    def __init__(self, url: str) -> None:
        self._client = httpx.AsyncClient(base_url=url, timeout=30.0, limits=httpx.Limits(max_connections=1))

    async def __aenter__(self) -> HttpxConnection:
        await self._client.__aenter__()
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self._client.__aexit__(None, None, None)

    async def request(self, method: str, path: str, body: bytes | None = None) -> tuple[int, bytes]:
        headers = {"Content-Type": "application/json"} if body is not None else None
        r = await self._client.request(method, path, content=body, headers=headers)
        return r.status_code, r.content


CLIENTS = {"raw": RawConnection, "httpx": HttpxConnection}


async def _load(
    url: str, clients: int, requests: int, make_pair: str, fleet_id: int | None, deadline_s: float, posts: list[float] | None = None,
    client: str = "raw",
) -> tuple[float, list[float], int]:
    """Run `requests` requests from `clients` workers; returns (seconds, latencies, errors); POST latencies also go to `posts`."""
    latencies: list[float] = []
    posts = posts if posts is not None else []
    errors = 0
    remaining = requests
    deadline = time.monotonic() + deadline_s
    connection = CLIENTS[client]

    def take(n: int) -> bool:  # one event loop: no lock needed between the check and the update
        nonlocal remaining
        if remaining < n:
            return False
        remaining -= n
        return True

    async def worker(i: int) -> None:
        nonlocal errors
        async with connection(url) as http:
            seq = 0
            while time.monotonic() < deadline and take(2):
                if make_pair == "tasks":
                    body = json.dumps({"fleet_id": fleet_id, "desk": seq % 3, "goal": (seq + i) % 3, "priority": seq % 2}).encode()
                    t0 = time.perf_counter()
                    status, answer = await http.request("POST", "/tasks", body)
                    latencies.append(time.perf_counter() - t0)
                    posts.append(latencies[-1])
                    if status != 201:
                        errors += 1
                        continue
                    t0 = time.perf_counter()
                    status, _ = await http.request("GET", f"/tasks/{json.loads(answer)['id']}")
                    latencies.append(time.perf_counter() - t0)
                    errors += status != 200
                else:
                    t0 = time.perf_counter()
                    status, _ = await http.request("POST", "/echo", json.dumps({"seq": seq}).encode())
                    latencies.append(time.perf_counter() - t0)
                    posts.append(latencies[-1])
                    errors += status != 200
                    t0 = time.perf_counter()
                    status, _ = await http.request("GET", "/healthz")
                    latencies.append(time.perf_counter() - t0)
                    errors += status != 200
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
    client_cpu: float = 0.0
    errors: int = 0
    latencies: list[float] = field(default_factory=list)
    posts: list[float] = field(default_factory=list)

    def report(self, name: str, database: str, rows: list[dict[str, object]]) -> float:
        """Prints the target's line and appends it to `rows` (the CSV); returns requests per second."""
        n = len(self.latencies)
        rows.append({"database": database, "target": name, "requests": n, "requests_per_s": round(n / self.seconds, 1),
                     "p50_ms": round(1000 * statistics.median(self.latencies), 3),
                     "p99_ms": round(1000 * _percentile(self.latencies, 0.99), 3),
                     "post_p50_ms": round(1000 * statistics.median(self.posts), 3),
                     "post_p99_ms": round(1000 * _percentile(self.posts, 0.99), 3),
                     "server_cpu_ms_per_request": round(1000 * self.cpu / n, 4),
                     "client_cpu_ms_per_request": round(1000 * self.client_cpu / n, 4), "errors": self.errors})
        print(f"  {name:<40} {n:>6} req {n / self.seconds:>7.0f} req/s  p50 {1000 * statistics.median(self.latencies):6.1f} ms  "
              f"p99 {1000 * _percentile(self.latencies, 0.99):6.1f} ms | POST p50 {1000 * statistics.median(self.posts):6.1f} ms  "
              f"p99 {1000 * _percentile(self.posts, 0.99):6.1f} ms | server CPU {1000 * self.cpu / n:5.2f} ms/req  (client {1000 * self.client_cpu / n:4.2f})  errors {self.errors}")
        return n / self.seconds


def _wait_bare(url: str) -> None:
    for _ in range(300):
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.05)
    raise RuntimeError("the bare FastAPI app did not start")


def _run_database(db_url: str, label: str, bare: tuple[str, int], policy_bytes: bytes, args: argparse.Namespace, log: Path,
                  rows: list[dict[str, object]]) -> None:
    server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=log)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            pid = http.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
            fleet = http.post("/fleets", json={"policy_id": pid, "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()
        print(f"{label}: {args.clients} concurrent clients ({args.client}), {args.requests} requests per target in {args.rounds} alternating "
              f"rounds, loopback; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        targets = {"bare": (bare[0], bare[1]), "tasks": (server.url, server.process.pid)}
        tallies = {kind: _Tally() for kind in targets}
        ticks, tick_seconds = 0, 0.0
        for kind, (url, _) in targets.items():  # warm-up
            asyncio.run(_load(url, args.clients, min(200, args.requests), kind, fleet["id"], 60, client=args.client))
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
                tick_started = time.monotonic()
                tally = tallies[kind]
                cpu0, client_cpu0 = _cpu_seconds(target_pid), time.process_time()
                seconds, lat, errors = asyncio.run(
                    _load(url, args.clients, per_round, kind, fleet["id"], args.time_limit, tally.posts, client=args.client))
                tally.cpu += max(0.0, _cpu_seconds(target_pid) - cpu0 - idle_rate[kind] * seconds)
                tally.client_cpu += time.process_time() - client_cpu0
                tally.seconds += seconds
                tally.latencies += lat
                tally.errors += errors
                with httpx.Client(base_url=server.url, timeout=30) as http:
                    detail = http.get(f"/fleets/{fleet['id']}").json()
                if kind == "tasks":
                    ticks += detail["tick"] - tick0
                    tick_seconds += time.monotonic() - tick_started
        database = db_url.split(":")[0]
        rate_bare = tallies["bare"].report("bare FastAPI (POST /echo + GET /healthz)", database, rows)
        rate_service = tallies["tasks"].report("service (POST /tasks + GET /tasks/{id})", database, rows)
        cpu_ratio = (tallies["bare"].cpu / len(tallies["bare"].latencies)) / (tallies["tasks"].cpu / len(tallies["tasks"].latencies))
        print(f"  service / bare: throughput {rate_service / rate_bare:.2f}x, CPU per request {1 / cpu_ratio:.2f}x (so at most "
              f"{cpu_ratio:.2f}x the bare rate when CPU-bound); the fleet ticked at {ticks / tick_seconds:.1f} ticks/s "
              f"(rate 10) during the service load; tasks now {detail['totals']['tasks']}, collisions {detail['collisions']}")
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.service_load")
    parser = make_parser(__doc__, csv_default="out/benchmarks/service_load.csv")
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--requests", type=int, default=5000, help="total requests per target (half POST, half GET)")
    parser.add_argument("--databases", default="sqlite,postgresql", help="comma-separated: sqlite, postgresql (throwaway cluster)")
    parser.add_argument("--database-url", default=None, help="instead of --databases: one existing, empty database")
    parser.add_argument("--time-limit", type=float, default=300.0, help="seconds per phase at most")
    parser.add_argument("--rounds", type=int, default=5, help="bare and service loads alternate this many times (the machine's noise hits both)")
    parser.add_argument("--client", choices=sorted(CLIENTS), default="raw",
                        help="raw: a lean HTTP/1.1 client on asyncio streams (default); httpx: httpx.AsyncClient, which costs more CPU "
                             "per request than the bare server")
    args = parser.parse_args(argv)

    from benchmarks.throwaway_pg import throwaway_postgres
    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    print(f"{os.cpu_count()} cores, shared: figures are noisy; compare the two lines of one database, taken one after the other")
    rows: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory(prefix="warehouse-load-") as tmp:
        bare_port = free_port()
        bare = subprocess.Popen([sys.executable, "-c", BARE_APP, str(bare_port)])
        try:
            bare_url = f"http://127.0.0.1:{bare_port}"
            _wait_bare(bare_url)
            if args.database_url:
                _run_database(args.database_url, args.database_url.split(":")[0], (bare_url, bare.pid), policy.to_bytes(), args,
                              Path(tmp) / "server.log", rows)
            for name in [] if args.database_url else [n.strip() for n in args.databases.split(",") if n.strip()]:
                if name == "sqlite":
                    _run_database(f"sqlite:///{tmp}/load.db", "sqlite (WAL, synchronous=NORMAL)", (bare_url, bare.pid), policy.to_bytes(), args,
                                  Path(tmp) / "sqlite.log", rows)
                elif name == "postgresql":
                    with throwaway_postgres() as url:
                        _run_database(url, "postgresql (throwaway cluster, default durability settings)", (bare_url, bare.pid),
                                      policy.to_bytes(),
                                      args, Path(tmp) / "pg.log", rows)
                else:
                    parser.error(f"--databases: unknown database {name!r} (expected sqlite or postgresql)")
        finally:
            bare.terminate()
            bare.wait(10)
    written = session.write_csv(args.csv, rows, extra={
        "clients": args.clients, "requests": args.requests, "rounds": args.rounds, "client": args.client})
    if written is not None:
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
