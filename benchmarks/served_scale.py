"""A served fleet of 1,000 robots: POST /fleets on the MovingAI warehouse, tasks flowing, for N minutes, on SQLite and PostgreSQL.

    .venv/bin/python -m benchmarks.served_scale [--minutes 10] [--robots 1000] [--rate 5] [--planner pibt] [--queued 300]
                                                [--databases sqlite,postgresql] [--map PATH] [--out DIR]

For each database (a temporary SQLite file; a throwaway PostgreSQL cluster started here), starts the
service in a uvicorn subprocess, converts `--map` (`warehouse layout convert`, one robot start per
robot, 40 desks and 40 goals, no humans), stores it (POST /layouts) and starts one fleet of `--robots`
robots at `--rate` ticks per second (POST /fleets). Then, for `--minutes` after the fleet's first tick:

- a feeder keeps about `--queued` tasks queued, topping up once a second with POST /tasks/batch (each
  item with an idempotency key), and remembers every task acknowledged (201);
- a prober GETs /healthz every 0.2 s (latency p50/p95);
- two stream clients read the fleet's WebSocket: one with `?deltas=true` (bytes per tick message, and the
  full first message), one without (bytes of the full tick message);
- a slow stream client (`?deltas=true`) reads one message a second: it must be dropped to the latest
  full message (resynchronised), not slow the fleet;
- every 5 s, the server process's CPU time and resident memory (/proc).

At the end: the achieved tick rate (ticks of the fleet over the run's seconds), tasks completed, and
lost (acknowledged tasks that GET /tasks does not find, which must be 0). Prints and writes
(``--out``: served_scale.csv and manifest.json) one row per database. Loopback only, Linux only (/proc).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from api.server import start_server_process
from benchmarks.batch_intake import write_study
from benchmarks.harness import Session
from benchmarks.harness import parser as make_parser
from benchmarks.service_load import _cpu_seconds, _percentile
from benchmarks.soak import rss_kib
from warehouse.fleet import POLICY_FREE

MAP = Path(__file__).resolve().parents[2] / "shared" / "maps" / "warehouse-10-20-10-2-1.map"
DESKS = GOALS = 40


@dataclass
class Run:
    """What the helpers of one run saw."""

    acknowledged: set[int] = field(default_factory=set)
    health_ms: list[float] = field(default_factory=list)
    health_errors: int = 0
    delta_bytes: list[int] = field(default_factory=list)
    full_bytes: list[int] = field(default_factory=list)
    first_full_bytes: int = 0
    slow_resyncs: int = 0
    slow_messages: int = 0
    post_errors: int = 0
    cpu: list[tuple[float, float]] = field(default_factory=list)
    rss_mib: list[float] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)


def _feeder(url: str, fleet_id: int, queued: int, run: Run) -> None:
    n = 0
    with httpx.Client(base_url=url, timeout=60) as http:
        while not run.stop.is_set():
            totals = http.get(f"/fleets/{fleet_id}").json()["totals"]["tasks"]
            missing = queued - int(totals.get("queued", 0))
            while missing > 0 and not run.stop.is_set():
                k = min(missing, 1000)
                items = [{"fleet_id": fleet_id, "desk": (n + i) % DESKS, "goal": (n + i * 7) % GOALS, "idempotency_key": f"scale-{n + i}"}
                         for i in range(k)]
                r = http.post("/tasks/batch", json={"tasks": items})
                if r.status_code == 201:
                    run.acknowledged.update(t["id"] for t in r.json()["tasks"])
                    n += k
                    missing -= k
                else:
                    run.post_errors += 1
                    break
            run.stop.wait(1.0)


def _prober(url: str, run: Run) -> None:
    with httpx.Client(base_url=url, timeout=10) as http:
        while not run.stop.is_set():
            t0 = time.perf_counter()
            try:
                ok = http.get("/healthz").status_code == 200
            except httpx.HTTPError:
                ok = False
            if ok:
                run.health_ms.append(1000 * (time.perf_counter() - t0))
            else:
                run.health_errors += 1
            run.stop.wait(0.2)


def _sampler(pid: int, run: Run) -> None:
    while not run.stop.is_set():
        run.cpu.append((time.monotonic(), _cpu_seconds(pid)))
        run.rss_mib.append(rss_kib(pid) / 1024)
        run.stop.wait(5.0)


async def _streams(ws_url: str, run: Run) -> None:
    from websockets.asyncio.client import connect

    async def reader(deltas: bool) -> None:
        async with connect(ws_url + ("?deltas=true" if deltas else ""), max_size=None) as ws:
            await ws.recv()  # the snapshot
            while not run.stop.is_set():
                try:
                    raw = await asyncio.wait_for(ws.recv(), 1.0)
                except TimeoutError:
                    continue
                size = len(raw)
                full = json.loads(raw)["full"]
                if not deltas:
                    run.full_bytes.append(size)
                elif full and not run.first_full_bytes:
                    run.first_full_bytes = size
                elif not full:
                    run.delta_bytes.append(size)

    async def slow() -> None:
        async with connect(ws_url + "?deltas=true", max_size=None, max_queue=1) as ws:
            await ws.recv()
            last = None
            while not run.stop.is_set():
                message = json.loads(await ws.recv())
                run.slow_messages += 1
                if message["full"] and last is not None:
                    run.slow_resyncs += 1
                last = message["seq"]
                await asyncio.sleep(1.0)

    async def watch() -> None:
        while not run.stop.is_set():
            await asyncio.sleep(0.2)

    tasks = [asyncio.create_task(c) for c in (reader(True), reader(False), slow())]
    await watch()
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def _lost(url: str, fleet_id: int, acknowledged: set[int]) -> int:
    found: set[int] = set()
    with httpx.Client(base_url=url, timeout=60) as http:
        cursor = None
        while True:
            params: dict[str, object] = {"fleet_id": fleet_id, "limit": 500}
            if cursor:
                params["cursor"] = cursor
            page = http.get("/tasks", params=params).json()
            found.update(t["id"] for t in page["items"])
            cursor = page["next_cursor"]
            if not cursor:
                break
    return len(acknowledged - found)


def _run_database(db_url: str, database: str, layout_text: str, a: argparse.Namespace, log: Path, rows: list[dict[str, object]]) -> None:
    server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=log)
    run = Run()
    try:
        with httpx.Client(base_url=server.url, timeout=300) as http:
            r = http.post("/layouts", json={"text": layout_text, "name": "warehouse-10-20-10-2-1"})
            r.raise_for_status()
            r = http.post("/fleets", json={"planner": a.planner, "layout_id": r.json()["id"], "robots": a.robots, "humans": 0,
                                            "tick_rate_hz": a.rate})
            r.raise_for_status()
            fleet_id = r.json()["id"]
            deadline = time.monotonic() + 600
            while http.get(f"/fleets/{fleet_id}").json()["tick"] < 1:  # the first tick builds the planner's tables
                if time.monotonic() > deadline:
                    raise RuntimeError("the fleet did not tick within 10 minutes")
                time.sleep(0.5)
            tick0, t0 = http.get(f"/fleets/{fleet_id}").json()["tick"], time.monotonic()
        print(f"{database}: fleet {fleet_id} ticking; {a.minutes} minutes at {a.rate} Hz target; load average "
              f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        threads = [threading.Thread(target=f, args=xs, daemon=True) for f, xs in (
            (_feeder, (server.url, fleet_id, a.queued, run)), (_prober, (server.url, run)), (_sampler, (server.process.pid, run)))]
        threads.append(threading.Thread(target=lambda: asyncio.run(_streams(
            server.url.replace("http://", "ws://") + f"/fleets/{fleet_id}/stream", run)), daemon=True))
        for th in threads:
            th.start()
        end = t0 + 60 * a.minutes
        while time.monotonic() < end:
            time.sleep(min(30.0, max(0.0, end - time.monotonic())))
            with httpx.Client(base_url=server.url, timeout=60) as http:
                detail = http.get(f"/fleets/{fleet_id}").json()
            elapsed = time.monotonic() - t0
            print(f"  {elapsed:6.0f} s: tick {detail['tick']} ({(detail['tick'] - tick0) / elapsed:.2f}/s), tasks "
                  f"{detail['totals']['tasks']}, healthz p50 {statistics.median(run.health_ms or [0]):.1f} ms")
        with httpx.Client(base_url=server.url, timeout=60) as http:
            detail = http.get(f"/fleets/{fleet_id}").json()
        seconds = time.monotonic() - t0
        run.stop.set()
        for th in threads:
            th.join(30)
        lost = _lost(server.url, fleet_id, run.acknowledged)
        (c0_t, c0), (c1_t, c1) = run.cpu[0], run.cpu[-1]
        row = {
            "database": database, "robots": a.robots, "planner": a.planner, "target_hz": a.rate, "minutes": round(seconds / 60, 2),
            "ticks": detail["tick"] - tick0, "tick_hz": round((detail["tick"] - tick0) / seconds, 2),
            "healthz_p50_ms": round(statistics.median(run.health_ms), 2), "healthz_p95_ms": round(_percentile(run.health_ms, 0.95), 2),
            "healthz_errors": run.health_errors,
            "server_cpu_percent": round(100 * (c1 - c0) / max(c1_t - c0_t, 1e-9), 1),
            "rss_mib_max": round(max(run.rss_mib), 1), "rss_mib_last": round(run.rss_mib[-1], 1),
            "delta_bytes_per_tick": round(statistics.median(run.delta_bytes)) if run.delta_bytes else "",
            "full_bytes_per_tick": round(statistics.median(run.full_bytes)) if run.full_bytes else "",
            "slow_client_resyncs": run.slow_resyncs, "tasks_acknowledged": len(run.acknowledged),
            "tasks_completed": int(detail["totals"]["tasks"].get("completed", 0)), "tasks_lost": lost, "post_errors": run.post_errors,
        }
        rows.append(row)
        print("  " + ", ".join(f"{k} {v}" for k, v in row.items()))
    finally:
        run.stop.set()
        server.stop()


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.served_scale")
    parser = make_parser(__doc__)
    parser.add_argument("--minutes", type=float, default=10.0, help="minutes per database after the first tick (default: 10)")
    parser.add_argument("--robots", type=int, default=1000, help="robots of the fleet (default: 1000)")
    parser.add_argument("--rate", type=float, default=5.0, help="the fleet's tick_rate_hz (default: 5)")
    parser.add_argument("--planner", default="pibt", choices=POLICY_FREE,
                        help="the fleet's planner (default: pibt)")
    parser.add_argument("--queued", type=int, default=300, help="tasks kept queued (default: 300)")
    parser.add_argument("--databases", default="sqlite,postgresql", help="comma-separated: sqlite, postgresql (default: both)")
    parser.add_argument("--map", default=str(MAP), help=f"the MovingAI map (default: {MAP})")
    parser.add_argument("--out", default="out/benchmarks/served_scale", help="folder of served_scale.csv and manifest.json "
                        "(default: out/benchmarks/served_scale; '' for none)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.databases.split(",") if n.strip()]
    for name in names:
        if name not in ("sqlite", "postgresql"):
            parser.error(f"--databases: unknown database {name!r} (expected sqlite or postgresql)")
    if not Path(args.map).is_file():
        parser.error(f"--map: no such file {args.map}")

    from benchmarks.throwaway_pg import throwaway_postgres

    rows: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory(prefix="warehouse-scale-") as tmp:
        layout = Path(tmp) / "layout.txt"
        subprocess.run([str(Path(sys.executable).with_name("warehouse")), "layout", "convert", args.map, "--out", str(layout), "--robots", str(args.robots),
                        "--desks", str(DESKS), "--goals", str(GOALS), "--humans", "0"], check=True, capture_output=True)
        text = layout.read_text()
        print(f"{os.cpu_count()} cores, shared: figures move with the machine's load (the manifest records it)")
        for name in names:
            if name == "sqlite":
                _run_database(f"sqlite:///{tmp}/scale.db", "sqlite", text, args, Path(tmp) / "sqlite.log", rows)
            else:
                with throwaway_postgres() as url:
                    _run_database(url, "postgresql", text, args, Path(tmp) / "pg.log", rows)
    if args.out and rows:
        written = write_study(session, Path(args.out), "served_scale.csv", rows, {
            "minutes": args.minutes, "robots": args.robots, "rate": args.rate, "planner": args.planner, "queued": args.queued,
            "map": Path(args.map).name})
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
