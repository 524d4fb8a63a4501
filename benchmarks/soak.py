"""Soak: tasks through 3 fleets for N minutes against a real uvicorn; does the server's memory or fd count grow?

    .venv/bin/python -m benchmarks.soak [--minutes 10] [--warmup 0.2] [--fleets 3] [--database-url URL] [--csv PATH]

Starts the service in a uvicorn subprocess on a temporary SQLite database (or
`--database-url`, an existing empty database), uploads a tiny policy and
creates `--fleets` fleets (3 robots, 2 humans, 10 Hz). Then, until the time is
up, a client keeps every fleet fed (about 4 tasks queued each: POST /tasks,
half of them with an Idempotency-Key that is sent twice), reads tasks back
(GET /tasks/{id}, GET /tasks?fleet_id=…), cancels one task in ten, reads
/fleets/{id}, and every 30 s opens a fleet's WebSocket stream for a few
messages. Every 5 s it samples the server process's resident memory (VmRSS)
and open file descriptors (/proc/PID/fd). Linux only (/proc).

Prints one line a minute, then the growth after warm-up (the first
`--warmup` fraction of the run): the mean of the last minute's samples
against the mean of the minute that follows warm-up. Target: under 10 %.
Every sample (seconds since the start, RSS, open fds) is written as a CSV,
the growth and the task counts in the manifest beside it.
"""

from __future__ import annotations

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
from benchmarks.harness import Session
from benchmarks.harness import parser as make_parser

SAMPLE_EVERY = 5.0


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


@dataclass
class Counts:
    posted: int = 0
    repeats_same: int = 0
    cancelled: int = 0
    reads: int = 0
    streams: int = 0
    errors: list[str] = field(default_factory=list)


def stream_a_few(url: str, fleet_id: int, messages: int = 5) -> None:
    from websockets.sync.client import connect

    ws_url = "ws://" + url[len("http://"):] + f"/fleets/{fleet_id}/stream"
    with connect(ws_url, open_timeout=10) as ws:
        for _ in range(messages):
            json.loads(ws.recv(timeout=10))


def feed(http: httpx.Client, fleet_ids: list[int], counts: Counts, seq: int) -> int:
    """One round: top every fleet up to ~4 queued tasks, read some back, cancel one in ten."""
    for fid in fleet_ids:
        queued = http.get("/tasks", params={"fleet_id": fid, "status": "queued", "limit": 50})
        counts.reads += 1
        if queued.status_code != 200:
            counts.errors.append(f"GET /tasks: {queued.status_code}")
            continue
        for _ in range(max(0, 4 - len(queued.json()["items"]))):
            seq += 1
            body = {"fleet_id": fid, "desk": seq % 3, "goal": (seq // 3) % 3, "priority": seq % 3}
            headers = {"Idempotency-Key": f"soak-{seq}"} if seq % 2 == 0 else {}
            r = http.post("/tasks", json=body, headers=headers)
            if r.status_code != 201:
                counts.errors.append(f"POST /tasks: {r.status_code} {r.text[:200]}")
                continue
            counts.posted += 1
            task_id = r.json()["id"]
            if headers:
                again = http.post("/tasks", json=body, headers=headers)
                if again.status_code == 200 and again.json()["id"] == task_id:
                    counts.repeats_same += 1
                else:
                    counts.errors.append(f"repeated key: {again.status_code} {again.text[:200]}")
            if seq % 10 == 0:
                c = http.post(f"/tasks/{task_id}/cancel")
                counts.cancelled += c.status_code == 200
                if c.status_code not in (200, 409):
                    counts.errors.append(f"cancel: {c.status_code}")
            g = http.get(f"/tasks/{task_id}")
            counts.reads += 1
            if g.status_code != 200:
                counts.errors.append(f"GET /tasks/{{id}}: {g.status_code}")
        f = http.get(f"/fleets/{fid}")
        counts.reads += 1
        if f.status_code != 200:
            counts.errors.append(f"GET /fleets/{{id}}: {f.status_code}")
    return seq


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.soak")
    parser = make_parser(__doc__, csv_default="out/benchmarks/soak.csv")
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--warmup", type=float, default=0.2, help="fraction of the run left out as warm-up")
    parser.add_argument("--fleets", type=int, default=3)
    parser.add_argument("--database-url", default=None)
    args = parser.parse_args(argv)
    if args.minutes * (1 - args.warmup) < 2 * SAMPLE_EVERY / 60:
        parser.error("--minutes: too short to compare anything after the warm-up")

    from curricula.train import train_policy

    policy, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    with tempfile.TemporaryDirectory(prefix="warehouse-soak-") as tmp:
        db_url = args.database_url or f"sqlite:///{tmp}/soak.db"
        server = start_server_process(db_url, env={"WAREHOUSE_LOG_LEVEL": "warning"}, log_path=Path(tmp) / "server.log")
        pid = server.process.pid
        counts = Counts()
        samples: list[tuple[float, int, int]] = []  # (seconds since start, RSS KiB, fds)
        try:
            with httpx.Client(base_url=server.url, timeout=30) as http:
                policy_id = http.post("/policies", files={"file": ("p.npz", policy.to_bytes())}).json()["id"]
                fleet_ids = [
                    http.post("/fleets", json={"policy_id": policy_id, "robots": 3, "humans": 2, "tick_rate_hz": 10}).json()["id"]
                    for _ in range(args.fleets)
                ]
                print(f"database {db_url.split(':')[0]}, {args.fleets} fleets, {args.minutes:g} min, warm-up {100 * args.warmup:.0f} %, "
                      f"server pid {pid}")
                print(f"{'min':>5} {'RSS MiB':>8} {'fds':>5} {'posted':>7} {'completed':>9} {'errors':>6}")
                start = time.monotonic()
                end = start + 60 * args.minutes
                next_sample = start
                next_stream = start + 30
                next_print = start + 60
                seq = 0
                while (now := time.monotonic()) < end:
                    if now >= next_sample:
                        samples.append((now - start, rss_kib(pid), open_fds(pid)))
                        next_sample += SAMPLE_EVERY
                    if now >= next_stream:
                        try:
                            stream_a_few(server.url, fleet_ids[counts.streams % len(fleet_ids)])
                            counts.streams += 1
                        except Exception as exc:
                            counts.errors.append(f"stream: {exc!r}")
                        next_stream += 30
                    seq = feed(http, fleet_ids, counts, seq)
                    if now >= next_print:
                        done = sum(http.get(f"/fleets/{f}").json()["totals"]["tasks"]["completed"] for f in fleet_ids)
                        _, rss, fds = samples[-1]
                        print(f"{(now - start) / 60:5.1f} {rss / 1024:8.1f} {fds:5d} {counts.posted:7d} {done:9d} {len(counts.errors):6d}",
                              flush=True)
                        next_print += 60
                    time.sleep(0.5)
                totals = [http.get(f"/fleets/{f}").json()["totals"]["tasks"] for f in fleet_ids]
        finally:
            server.stop()
    duration = 60 * args.minutes
    warm = args.warmup * duration
    window = min(60.0, (duration - warm) / 2)
    first = [s for s in samples if warm <= s[0] < warm + window]
    last = [s for s in samples if s[0] >= duration - window]
    print(f"tasks: posted {counts.posted}, repeated keys answered with the same task {counts.repeats_same}, cancelled {counts.cancelled}, "
          f"reads {counts.reads}, streams {counts.streams}; by status at the end: "
          + ", ".join(f"{k} {sum(t[k] for t in totals)}" for k in totals[0]))
    growth = {}
    for name, col in (("RSS", 1), ("open fds", 2)):
        a = statistics.mean(s[col] for s in first)
        b = statistics.mean(s[col] for s in last)
        growth[name] = round((b - a) / a, 4)
        unit = " MiB" if col == 1 else ""
        scale = 1024 if col == 1 else 1
        print(f"{name:<9} after warm-up {a / scale:8.1f}{unit}  at the end {b / scale:8.1f}{unit}  growth {100 * (b - a) / a:+6.1f} %  "
              f"(max {max(s[col] for s in samples) / scale:.1f}{unit}, {len(samples)} samples)")
    if counts.errors:
        print(f"{len(counts.errors)} errors, first: {counts.errors[:3]}")
    written = session.write_csv(
        args.csv, [{"seconds": round(t, 1), "rss_kib": rss, "open_fds": fds} for t, rss, fds in samples],
        ("seconds", "rss_kib", "open_fds"),
        extra={"growth_after_warmup": growth, "posted": counts.posted, "cancelled": counts.cancelled,
               "reads": counts.reads, "streams": counts.streams, "errors": len(counts.errors),
               "tasks_by_status": {k: sum(t[k] for t in totals) for k in totals[0]}})
    if written is not None:
        print(f"wrote {written}")
    return 1 if counts.errors else 0


if __name__ == "__main__":
    sys.exit(main())
