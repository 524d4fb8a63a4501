"""Tasks accepted per second: POST /tasks/batch beside single POST /tasks, against the service in a uvicorn subprocess.

    .venv/bin/python -m benchmarks.batch_intake [--tasks 20000] [--batch 1000] [--clients 20] [--batch-clients 2] [--rounds 3]
                                                [--databases sqlite,postgresql] [--out DIR]

For each database (a temporary SQLite file; a throwaway PostgreSQL cluster started here, as the API
tests do), starts the service on a free 127.0.0.1 port, uploads a tiny policy and creates one fleet
ticking at 10 Hz (its dispatch writes compete with the intake, as in use). Then, in `--rounds`
alternating rounds (so that a busy moment of a shared machine falls on both), `--tasks` tasks in
total are posted one per request by `--clients` keep-alive connections, and as many in batches of
`--batch` by `--batch-clients` connections (every item with its own idempotency key, as a client
that retries would send them). A task counts as accepted when its answer (201) is in: it is stored.
Prints and writes (``--out``: batch_intake.csv and manifest.json) tasks/s, request latency p50/p99, and the server's CPU time per task.
Only loopback traffic; bounded in count, and every phase has a time limit.
"""

from __future__ import annotations

import argparse
import asyncio
import csv
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from api.server import start_server_process
from benchmarks.harness import Session, positive_int
from benchmarks.harness import parser as make_parser
from benchmarks.service_load import RawConnection, _cpu_seconds, _percentile


async def _post_load(url: str, clients: int, tasks: int, batch: int, fleet_id: int, deadline_s: float, tag: str
                     ) -> tuple[float, int, list[float], int]:
    """Post `tasks` tasks, `batch` per request (1: POST /tasks), from `clients` connections; (seconds, accepted, latencies, errors)."""
    latencies: list[float] = []
    accepted = errors = 0
    next_task = 0
    deadline = time.monotonic() + deadline_s

    async def worker() -> None:
        nonlocal accepted, errors, next_task
        async with RawConnection(url) as http:
            while time.monotonic() < deadline and next_task < tasks:
                first, n = next_task, min(batch, tasks - next_task)
                next_task += n  # one event loop: no lock needed between the check and the update
                items = [{"fleet_id": fleet_id, "desk": i % 3, "goal": (i + 1) % 3, "priority": i % 2} for i in range(first, first + n)]
                t0 = time.perf_counter()
                if batch == 1:
                    status, _ = await http.request("POST", "/tasks", json.dumps(items[0]).encode())
                else:
                    for i, item in enumerate(items):
                        item["idempotency_key"] = f"{tag}-{first + i}"
                    status, _ = await http.request("POST", "/tasks/batch", json.dumps({"tasks": items}).encode())
                latencies.append(time.perf_counter() - t0)
                if status == 201:
                    accepted += n
                else:
                    errors += 1

    started = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(clients)))
    return time.perf_counter() - started, accepted, latencies, errors


def write_study(session: Session, out: Path, name: str, rows: list[dict[str, object]], extra: dict[str, object]) -> Path:
    """OUT/NAME (the rows as CSV) and OUT/manifest.json with the keys warehouse/report.py reads (command, commit, date, load)."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / name
    with open(csv_path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    m = session.manifest(extra)
    start, end = m["load_average_start"], m["load_average_end"]
    manifest = {**m, "command": m["command"], "commit": str(m["git_commit"])[:12], "date": str(m["date"])[:10],
                "load": f"{start[0]:.1f} at the start, {end[0]:.1f} at the end (1-minute load average, {m['cpus']} cores)"}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return csv_path


@dataclass
class _Tally:
    seconds: float = 0.0
    accepted: int = 0
    errors: int = 0
    cpu: float = 0.0
    latencies: list[float] = field(default_factory=list)


def _run_database(db_url: str, database: str, policy_bytes: bytes, a: argparse.Namespace, log: Path, rows: list[dict[str, object]]) -> None:
    server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=log)
    try:
        with httpx.Client(base_url=server.url, timeout=60) as http:
            pid = http.post("/policies", files={"file": ("p.npz", policy_bytes)}).json()["id"]
            fleet_id = http.post("/fleets", json={"policy_id": pid, "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()["id"]
        modes = {"single POST /tasks": (a.clients, 1), f"POST /tasks/batch ({a.batch} per request)": (a.batch_clients, a.batch)}
        print(f"{database}: {a.tasks} tasks per mode in {a.rounds} alternating rounds, loopback; load average "
              f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        for clients, batch in modes.values():  # warm-up
            asyncio.run(_post_load(server.url, clients, 2 * batch if batch > 1 else 200, batch, fleet_id, 60, f"warm-{batch}"))
        tally = {name: _Tally() for name in modes}
        per_round = max(1, a.tasks // a.rounds)
        for r in range(a.rounds):
            for name, (clients, batch) in modes.items():
                cpu0 = _cpu_seconds(server.process.pid)
                seconds, accepted, latencies, errors = asyncio.run(
                    _post_load(server.url, clients, per_round, batch, fleet_id, a.time_limit, f"r{r}-{batch}"))
                t = tally[name]
                t.cpu += _cpu_seconds(server.process.pid) - cpu0
                t.seconds += seconds
                t.accepted += accepted
                t.latencies += latencies
                t.errors += errors
        for name, (clients, batch) in modes.items():
            t = tally[name]
            rate = t.accepted / t.seconds
            row = {"database": database, "mode": name, "batch": batch, "clients": clients, "tasks": t.accepted,
                   "tasks_per_s": round(rate, 1), "request_p50_ms": round(1000 * statistics.median(t.latencies), 2),
                   "request_p99_ms": round(1000 * _percentile(t.latencies, 0.99), 2),
                   "server_cpu_us_per_task": round(1e6 * t.cpu / max(t.accepted, 1), 1), "errors": t.errors}
            rows.append(row)
            print(f"  {name:<36} {t.accepted:>7} tasks {rate:>9.0f} tasks/s  request p50 {row['request_p50_ms']:8.2f} ms  "
                  f"p99 {row['request_p99_ms']:8.2f} ms  server CPU {row['server_cpu_us_per_task']:7.1f} us/task  errors {t.errors}")
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.batch_intake")
    parser = make_parser(__doc__)
    parser.add_argument("--out", default="out/benchmarks/batch_intake", help="folder of batch_intake.csv and manifest.json "
                        "(default: out/benchmarks/batch_intake; '' for none)")
    parser.add_argument("--tasks", type=positive_int, default=20000, help="tasks per mode, over all rounds (default: 20000)")
    parser.add_argument("--batch", type=positive_int, default=1000, help="tasks per POST /tasks/batch, at most 1000 (default: 1000)")
    parser.add_argument("--clients", type=positive_int, default=20, help="connections posting single tasks (default: 20)")
    parser.add_argument("--batch-clients", type=positive_int, default=2, help="connections posting batches (default: 2)")
    parser.add_argument("--rounds", type=positive_int, default=3, help="the two modes alternate this many times (default: 3)")
    parser.add_argument("--databases", default="sqlite,postgresql", help="comma-separated: sqlite, postgresql (default: both)")
    parser.add_argument("--time-limit", type=float, default=300.0, help="seconds per phase at most (default: 300)")
    args = parser.parse_args(argv)
    if args.batch > 1000:
        parser.error(f"--batch: {args.batch} is more than a batch may hold (1000)")
    names = [n.strip() for n in args.databases.split(",") if n.strip()]
    for name in names:
        if name not in ("sqlite", "postgresql"):
            parser.error(f"--databases: unknown database {name!r} (expected sqlite or postgresql)")

    from benchmarks.throwaway_pg import throwaway_postgres
    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    print(f"{os.cpu_count()} cores, shared: figures are noisy; compare the two lines of one database, taken one after the other")
    rows: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory(prefix="warehouse-batch-") as tmp:
        for name in names:
            if name == "sqlite":
                _run_database(f"sqlite:///{tmp}/intake.db", "sqlite", policy.to_bytes(), args, Path(tmp) / "sqlite.log", rows)
            else:
                with throwaway_postgres() as url:
                    _run_database(url, "postgresql", policy.to_bytes(), args, Path(tmp) / "pg.log", rows)
    if args.out:
        written = write_study(session, Path(args.out), "batch_intake.csv", rows, {
            "tasks": args.tasks, "batch": args.batch, "clients": args.clients, "batch_clients": args.batch_clients, "rounds": args.rounds})
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
