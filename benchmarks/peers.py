"""Our environment's speed against its peers, RWARE and POGEMA, in agent-steps per second.

    .venv/bin/python -m benchmarks.peers [--steps 20000] [--reps 3] [--seed 0] [--baseline DIR] [--csv PATH]

RWARE and POGEMA pin other gymnasium/numpy/pydantic versions than ours, so
each gets its own virtual environment under .cache/peers/ (python -m venv,
then pip install of the pinned release; made once, reused). In the same
invocation a small measurement script runs inside each of them through
subprocess, then `benchmarks.env_throughput` runs for ours, and one table compares
them all (also written as a CSV, the ratios in the manifest beside it).

What is measured, for everyone: uniformly random actions drawn in advance
from a seeded numpy generator (outside the clock), resets included in the
clock, the median of `--reps` runs of `--steps` env steps. An agent-step is
one step of one agent still in play:

* RWARE 2.0 (`gymnasium.make("rware-tiny-2ag-v2")`, `"rware-medium-10ag-v2"`):
  agents never leave; the single `done` flag turns true at the registered
  `max_steps` = 500, and the env is then reset. Five actions (noop,
  forward, left, right, toggle load); flattened vector observations.
* POGEMA 1.4 (`pogema_v0(grid_config=GridConfig(size=..., density=...,
  num_agents=..., seed=..., max_episode_steps=200))`, the raw env, no
  PettingZoo wrapper): an agent leaves when it reaches its target
  (`on_target="finish"`, the default); `MultiTimeLimit` truncates every
  agent after `max_episode_steps` (set to 200, our `max_steps`; POGEMA's
  default is 64), and the env is reset when every agent is terminated or
  truncated. A fixed `seed` gives the same map and starts at every reset.
  Five actions (idle, up, down, left, right); default (3, 11, 11) views.
* Ours: stage 4, see `env_throughput.py` (a crash removes a robot, so few
  robots stay on the floor under random actions).

`--baseline DIR` also runs DIR's `benchmarks.env_throughput` (another
checkout of this project, e.g. ``mkdir /tmp/old && git archive main | tar -x -C /tmp/old``; it
imports DIR's own `warehouse`) in the same invocation, one run of each in
turn (`--reps` times; the median run is kept), and prints our ParallelEnv
against it (Dict and flat, the median of the rounds' ratios, each round's in brackets): a
change's gain measured under the same machine load.

Ratios are ours / peer: our ParallelEnv against POGEMA at the same grid size
and agent count, and against RWARE (a different task and grid: only a rough
scale). Figures are printed, never asserted; see benchmarks/README.md.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import venv
from pathlib import Path
from typing import Any

from benchmarks.harness import ROOT, Session, parser

CACHE = ROOT / ".cache" / "peers"
PEERS = {"rware": "rware==2.0.0", "pogema": "pogema==1.4.0"}

# Run inside the peer's venv: argv = steps reps seed; prints one JSON list.
RWARE_SCRIPT = r"""
import json, statistics, sys, time
from importlib.metadata import version
import gymnasium, numpy as np, rware  # importing rware registers its environments

steps, reps, seed = (int(a) for a in sys.argv[1:4])
rows = []
for name in ("rware-tiny-2ag-v2", "rware-medium-10ag-v2"):
    env = gymnasium.make(name)
    n = env.unwrapped.n_agents
    acts = np.random.default_rng([2, seed]).integers(0, 5, size=(steps, n)).tolist()
    times = []
    for _ in range(reps):
        episodes = 1
        t0 = time.perf_counter()
        env.reset(seed=seed)
        for a in acts:
            _, _, done, truncated, _ = env.step(a)
            if done or truncated:
                env.reset()
                episodes += 1
        times.append(time.perf_counter() - t0)
    sec = statistics.median(times)
    grid = env.unwrapped.grid_size
    rows.append({"peer": "rware", "name": name, "grid": f"{grid[0]}x{grid[1]}", "agents": n, "steps": steps,
                 "agent_steps": steps * n, "episodes": episodes, "seconds": sec,
                 "agent_steps_per_s": steps * n / sec, "version": version("rware")})
print(json.dumps(rows))
"""

POGEMA_SCRIPT = r"""
import json, statistics, sys, time
import numpy as np, pogema
from pogema import GridConfig, pogema_v0

steps, reps, seed = (int(a) for a in sys.argv[1:4])
only = sys.argv[4].split(",") if len(sys.argv) > 4 else None  # e.g. "21x21-3"
rows = []
for size, agents in ((21, 3), (21, 32), (64, 256)):
    if only and f"{size}x{size}-{agents}" not in only:
        continue
    cfg = GridConfig(size=size, density=0.2, num_agents=agents, seed=seed, max_episode_steps=200)
    env = pogema_v0(grid_config=cfg)
    acts = np.random.default_rng([2, seed]).integers(0, 5, size=(steps, agents)).tolist()
    times = []
    for _ in range(reps):
        agent_steps, episodes = 0, 1
        t0 = time.perf_counter()
        env.reset()
        live = agents
        for a in acts:
            agent_steps += live
            _, _, terminated, truncated, _ = env.step(a)
            over = [te or tr for te, tr in zip(terminated, truncated)]
            if all(over):
                env.reset()
                episodes += 1
                live = agents
            else:
                live = agents - sum(terminated)
        times.append(time.perf_counter() - t0)
    sec = statistics.median(times)
    rows.append({"peer": "pogema", "name": f"pogema-{size}x{size}-{agents}", "grid": f"{size}x{size}",
                 "agents": agents, "steps": steps, "agent_steps": agent_steps, "episodes": episodes,
                 "seconds": sec, "agent_steps_per_s": agent_steps / sec, "version": pogema.__version__})
print(json.dumps(rows))
"""


def peer_python(name: str) -> Path:
    """The peer's venv interpreter, creating the venv and installing the pinned release once."""
    home = CACHE / name
    python = home / "bin" / "python"
    marker = home / ".installed"
    if not (python.exists() and marker.exists() and marker.read_text() == PEERS[name]):
        print(f"setting up {home} ({PEERS[name]}) ...", flush=True)
        venv.EnvBuilder(with_pip=True, clear=True).create(home)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", PEERS[name]],
                       check=True)
        marker.write_text(PEERS[name])
    return python


def run_peer(name: str, script: str, steps: int, reps: int, seed: int, only: str | None = None) -> list[dict[str, Any]]:
    """The peer's measurement rows (POGEMA's: only the configuration `only`, e.g. ``21x21-3``, if given)."""
    python = peer_python(name)
    path = CACHE / f"measure_{name}.py"
    path.write_text(script)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([str(python), str(path), str(steps), str(reps), str(seed)] + ([only] if only else []),
                         check=True, capture_output=True, text=True, cwd=CACHE, env=env)
    rows: list[dict[str, Any]] = json.loads(out.stdout.strip().splitlines()[-1])
    return rows


def run_ours(steps: int, reps: int, seed: int, root: Path = ROOT, flat: bool = False,
             only: str | None = None) -> dict[str, Any]:
    """`benchmarks.env_throughput --json` of the checkout at `root`, run in `root` so that it imports that
    checkout's code (as ``python -m``, or by file path in a checkout without `benchmarks.harness`); with
    `flat`, also its flat-observation env (``--flat``: rows ``env_flat``); `only`: one configuration."""
    script = (["-m", "benchmarks.env_throughput"] if (root / "benchmarks" / "harness.py").exists()
              else [str(root / "benchmarks" / "env_throughput.py")])
    cmd = [sys.executable, *script, "--json",
           "--steps", str(steps), "--reps", str(reps), "--seed", str(seed)] + (["--only", only] if only else [])
    out = subprocess.run(cmd + (["--flat"] if flat else []), check=True, capture_output=True, text=True, cwd=root)
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


KINDS = ("core", "env", "env_flat")
"""`env_throughput.py`'s row kinds: the bare `WarehouseSim`, the default `ParallelEnv`, and the
`ParallelEnv` with flat observations and infos off."""
KIND_LABELS = {"core": "WarehouseSim", "env": "ParallelEnv", "env_flat": "ParallelEnv flat"}


def merge_runs(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One `run_ours` result from several single runs: per row and kind, the run of median speed."""
    merged = runs[0]
    for k, row in enumerate(merged["rows"]):
        for kind in KINDS:
            if kind in row:
                picks = sorted((r["rows"][k][kind] for r in runs), key=lambda m: m["agent_steps_per_s"])
                row[kind] = picks[len(picks) // 2]
        if "core" in row and "env" in row:
            row["adapter_overhead"] = row["core"]["agent_steps_per_s"] / row["env"]["agent_steps_per_s"] - 1.0
    return merged


CSV_FIELDS = ("environment", "grid", "agents", "episodes", "agent_steps", "agent_steps_per_s", "ticks_per_s")
"""Columns of the CSV: the printed table's, one row per environment and configuration."""


def _print_rows(who: str, rows: list[dict[str, Any]], table: list[dict[str, Any]]) -> None:
    """One table line per environment kind (core `WarehouseSim`, `ParallelEnv`) of `rows` (`run_ours`),
    also appended to `table` (the CSV's rows)."""
    for row in rows:
        for kind in KINDS:
            if kind in row:
                r = row[kind]
                label = f"{who} {KIND_LABELS[kind]} {row['name']}"
                print(f"{label:<34} {row['grid']:>6} {row['robots']:>6} {r['episodes']:>8,} {r['agent_steps']:>11,} "
                      f"{r['agent_steps_per_s']:>13,.0f} {r['steps_per_s']:>9,.0f}")
                table.append({"environment": label, "grid": row["grid"], "agents": row["robots"],
                              "episodes": r["episodes"], "agent_steps": r["agent_steps"],
                              "agent_steps_per_s": round(r["agent_steps_per_s"]),
                              "ticks_per_s": round(r["steps_per_s"])})


CONFIGS = ("21x21-3", "21x21-32", "64x64-256")
"""The configurations measured for POGEMA and for us (`env_throughput.SETUPS`' names)."""


def join_rows(results: list[dict[str, Any]]) -> dict[str, Any]:
    """One `run_ours` result from runs of one configuration each."""
    joined = dict(results[0])
    joined["rows"] = [row for r in results for row in r["rows"]]
    return joined


def merge_peer(runs: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """One `run_peer` result from several single runs: per row, the run of median speed."""
    return [sorted(rows, key=lambda r: r["agent_steps_per_s"])[len(rows) // 2] for rows in zip(*runs, strict=True)]


def pogema_ratios(ours_runs: list[dict[str, Any]], pogema_runs: list[list[dict[str, Any]]],
                  name: str, kind: str) -> list[float]:
    """Per round, our `kind` row `name` over POGEMA's row of the same grid and agent count (that round's)."""
    ratios = []
    for ours, peer in zip(ours_runs, pogema_runs, strict=True):
        row = next(r for r in ours["rows"] if r["name"] == name)
        match = [p for p in peer if (p["grid"], p["agents"]) == (row["grid"], row["robots"])]
        if match and kind in row:
            ratios.append(row[kind]["agent_steps_per_s"] / match[0]["agent_steps_per_s"])
    return ratios


def baseline_ratios(ours_runs: list[dict[str, Any]], base_runs: list[dict[str, Any]], name: str,
                    kind: str) -> list[float]:
    """Per round, our `kind` row `name` over the baseline's (that round's; none if either lacks it)."""
    ratios = []
    for ours, base in zip(ours_runs, base_runs, strict=False):
        mine = next(r for r in ours["rows"] if r["name"] == name)
        old = next((r for r in base["rows"] if r["name"] == name), None)
        if old is not None and kind in mine and kind in old:
            ratios.append(mine[kind]["agent_steps_per_s"] / old[kind]["agent_steps_per_s"])
    return ratios


def main(argv: list[str] | None = None) -> None:
    session = Session(argv, "benchmarks.peers")
    ap = parser(__doc__, csv_default="out/benchmarks/peers.csv")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--reps", type=int, default=5, help="rounds: one POGEMA run, then one of ours, in turn")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-flat", action="store_true", help="skip the flat-observation ParallelEnv rows")
    ap.add_argument("--baseline", type=Path, metavar="DIR",
                    help="another checkout whose ParallelEnv is measured after ours and compared to it")
    args = ap.parse_args(argv)
    CACHE.mkdir(parents=True, exist_ok=True)
    rware = run_peer("rware", RWARE_SCRIPT, args.steps, args.reps, args.seed)
    # Rounds of POGEMA, ours (and the baseline) in turn, one run each, so that a busy spell on the
    # shared machine hits all alike; the ratios are taken round by round.
    # Within a round, configuration by configuration, so that POGEMA's run and ours are seconds apart.
    pogema_runs, ours_runs, base_runs = [], [], []
    for _ in range(args.reps):
        peer_round: list[dict[str, Any]] = []
        ours_round: list[dict[str, Any]] = []
        base_round: list[dict[str, Any]] = []
        for name in CONFIGS:
            peer_round += run_peer("pogema", POGEMA_SCRIPT, args.steps, 1, args.seed, only=name)
            ours_round.append(run_ours(args.steps, 1, args.seed, flat=not args.no_flat, only=name))
            if args.baseline:
                base_round.append(run_ours(args.steps, 1, args.seed, args.baseline.resolve(), flat=not args.no_flat,
                                           only=name))
        pogema_runs.append(peer_round)
        ours_runs.append(join_rows(ours_round))
        if base_round:
            base_runs.append(join_rows(base_round))
    peers = rware + merge_peer(pogema_runs)
    ours = merge_runs(ours_runs)
    base = merge_runs(base_runs) if base_runs else None

    print(f"{args.steps:,} random-action steps per run; {args.reps} rounds of POGEMA, ours"
          f"{', baseline' if base else ''} in turn; the median run of each; resets included")
    print(f"{'environment':<34} {'grid':>6} {'agents':>6} {'episodes':>8} {'agent-steps':>11} {'agent-steps/s':>13} {'ticks/s':>9}")
    table: list[dict[str, Any]] = []
    for p in peers:
        label = f"{p['peer']} {p['version']} {p['name'].removeprefix('pogema-')}"
        print(f"{label:<34} {p['grid']:>6} {p['agents']:>6} {p['episodes']:>8,} {p['agent_steps']:>11,} "
              f"{p['agent_steps_per_s']:>13,.0f} {p['steps'] / p['seconds']:>9,.0f}")
        table.append({"environment": label, "grid": p["grid"], "agents": p["agents"], "episodes": p["episodes"],
                      "agent_steps": p["agent_steps"], "agent_steps_per_s": round(p["agent_steps_per_s"]),
                      "ticks_per_s": round(p["steps"] / p["seconds"])})
    _print_rows("ours", ours["rows"], table)
    if ours["env_skipped"]:
        print(f"our ParallelEnv skipped: {ours['env_skipped']}")
    _print_rows("baseline", base["rows"] if base else [], table)
    ratios_out: dict[str, list[float]] = {}

    print("\nratios, ours / peer (agent-steps/s); against POGEMA: the median of the rounds' ratios, each "
          "round's in brackets")
    rware_rows = [p for p in peers if p["peer"] == "rware"]
    for row in ours["rows"]:
        for kind in ("env", "env_flat") if "env" in row else ("core",):
            if kind not in row:
                continue
            mine = row[kind]["agent_steps_per_s"]
            what = KIND_LABELS[kind] if "env" in row else "WarehouseSim (env skipped)"
            ratios = pogema_ratios(ours_runs, pogema_runs, row["name"], kind)
            if ratios:
                ratios_out[f"{kind} {row['name']} / pogema"] = [round(r, 4) for r in ratios]
                ratio = statistics.median(ratios)
                # The compiled core's targets: 6x POGEMA at 3 agents, 4x at 32 and 256 (the first was 1x).
                goal = 6.0 if row["robots"] <= 3 else 4.0
                verdict = "meets" if ratio >= goal else f"misses by {100 * (1 - ratio / goal):.0f}%"
                each = ", ".join(f"{r:.2f}" for r in ratios)
                print(f"  {what:<16} {row['name']:<10} vs POGEMA: {ratio:6.2f}x [{each}]  "
                      f"(target >= {goal:g}x: {verdict})")
            for p in rware_rows:
                ratio = mine / p["agent_steps_per_s"]
                verdict = "meets" if ratio >= 10 else f"misses by {100 * (1 - ratio / 10):.0f}%"
                print(f"  {what:<16} {row['name']:<10} vs {p['name']:<20}: {ratio:6.2f}x  (target >= 10x: {verdict})")
        for kind in ("env", "env_flat"):
            ratios = baseline_ratios(ours_runs, base_runs, row["name"], kind)
            if ratios:
                ratios_out[f"{kind} {row['name']} / baseline"] = [round(r, 4) for r in ratios]
                each = ", ".join(f"{r:.2f}" for r in ratios)
                print(f"  {KIND_LABELS[kind]:<16} {row['name']:<10} vs baseline {args.baseline}: "
                      f"{statistics.median(ratios):6.2f}x [{each}]")
        if "adapter_overhead" in row:
            ov = row["adapter_overhead"]
            verdict = "meets" if ov < 0.15 else "misses"
            print(f"  adapter overhead {row['name']:<10} (ParallelEnv vs WarehouseSim): {100 * ov:6.1f}%  "
                  f"(target < 15%: {verdict})")
    written = session.write_csv(args.csv, table, CSV_FIELDS, extra={
        "steps": args.steps, "rounds": args.reps, "seed": args.seed,
        "baseline": None if args.baseline is None else str(args.baseline), "ratios_by_round": ratios_out})
    if written is not None:
        print(f"wrote {written}")


if __name__ == "__main__":
    main()
