"""What idle fleets cost: server CPU and /healthz latency with N fleets ticking and no tasks.

    .venv/bin/python -m benchmarks.idle_fleets [--fleets 60] [--rate 10] [--seconds 15] [--postgresql | --database-url URL]
        [--csv out/benchmarks/idle_fleets.csv]

Starts the service in a uvicorn subprocess on a temporary SQLite database (or
a throwaway PostgreSQL cluster with `--postgresql`, or `--database-url`, an
existing empty database), uploads a tiny policy, then measures twice over
`--seconds`: with no fleet, and after creating `--fleets` fleets (3 robots, 2
humans, `--rate` Hz, no task). Each phase reports the server process's CPU
(user + system time from /proc/PID/stat over wall time; 100 % is one core)
and the /healthz latency, sampled 10 times a second, printed and written as a CSV (one row per
phase, the manifest beside it). Linux only (/proc).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

from api.server import start_server_process
from benchmarks.harness import Session
from benchmarks.harness import parser as make_parser


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process `pid` (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))]


def measure(http: httpx.Client, pid: int, seconds: float) -> tuple[float, list[float]]:
    """(CPU % of one core, /healthz latencies in ms) over `seconds`."""
    latencies: list[float] = []
    c0, t0 = cpu_seconds(pid), time.monotonic()
    while time.monotonic() - t0 < seconds:
        s = time.perf_counter()
        r = http.get("/healthz")
        latencies.append(1000 * (time.perf_counter() - s))
        r.raise_for_status()
        time.sleep(0.1)
    c1, t1 = cpu_seconds(pid), time.monotonic()
    return 100.0 * (c1 - c0) / (t1 - t0), latencies


def report(name: str, cpu: float, lat: list[float]) -> dict[str, float | int | str]:
    """Prints one phase's line; returns it as a CSV row."""
    print(f"{name:<28} CPU {cpu:6.1f} % of a core   /healthz p50 {statistics.median(lat):7.2f} ms  "
          f"p99 {percentile(lat, 0.99):7.2f} ms  max {max(lat):7.2f} ms  ({len(lat)} samples)")
    return {"phase": name, "cpu_percent": round(cpu, 2), "healthz_p50_ms": round(statistics.median(lat), 3),
            "healthz_p99_ms": round(percentile(lat, 0.99), 3), "healthz_max_ms": round(max(lat), 3),
            "samples": len(lat)}


def main(argv: list[str] | None = None) -> int:
    parser = make_parser(__doc__, csv_default="out/benchmarks/idle_fleets.csv")
    parser.add_argument("--fleets", type=int, default=60)
    parser.add_argument("--rate", type=float, default=10.0, help="tick rate of each fleet, Hz")
    parser.add_argument("--seconds", type=float, default=15.0, help="length of each measured phase")
    parser.add_argument("--database-url", default=None)
    parser.add_argument("--postgresql", action="store_true", help="on a throwaway PostgreSQL cluster started here")
    session = Session(argv, "benchmarks.idle_fleets")
    args = parser.parse_args(argv)
    if args.postgresql:
        from benchmarks.throwaway_pg import throwaway_postgres

        with throwaway_postgres() as url:
            return run(args, url, session)
    return run(args, args.database_url, session)


def run(args: argparse.Namespace, database_url: str | None, session: Session) -> int:
    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    with tempfile.TemporaryDirectory(prefix="warehouse-idle-") as tmp:
        db_url = database_url or f"sqlite:///{tmp}/idle.db"
        server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=Path(tmp) / "server.log")
        try:
            pid = server.process.pid
            with httpx.Client(base_url=server.url, timeout=30) as http:
                policy_id = http.post("/policies", files={"file": ("p.npz", policy.to_bytes())}).json()["id"]
                print(f"database {db_url.split(':')[0]}, {args.fleets} fleets at {args.rate:g} Hz, {args.seconds:g} s per phase, "
                      f"{os.cpu_count()} cores (shared machine: figures are noisy)")
                time.sleep(1.0)
                rows = [report("no fleet", *measure(http, pid, args.seconds))]
                for _ in range(args.fleets):
                    r = http.post("/fleets", json={"policy_id": policy_id, "robots": 3, "humans": 2, "tick_rate_hz": args.rate})
                    r.raise_for_status()
                time.sleep(2.0)  # let every fleet thread start and settle
                rows.append(report(f"{args.fleets} idle fleets", *measure(http, pid, args.seconds)))
                ticks = [f["tick"] for f in http.get("/fleets").json()]
            print(f"fleet ticks stored so far: min {min(ticks)}, max {max(ticks)}")
            written = session.write_csv(args.csv, rows, extra={
                "database": db_url.split(":")[0], "fleets": args.fleets, "rate_hz": args.rate,
                "seconds_per_phase": args.seconds, "fleet_ticks_min": min(ticks), "fleet_ticks_max": max(ticks)})
            if written is not None:
                print(f"wrote {written}")
        finally:
            server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
