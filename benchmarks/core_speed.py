"""The compiled core against the pure-Python core it replaced, in one run.

    .venv/bin/python -m benchmarks.core_speed [--reps 3] [--old-ref 62e96ef] [--skip-old] [--csv PATH]

Prints, each beside the old figure:

* one `tl-cl` run, thesis schedule, default layout (tuned, tuned4 and faithful; the old core's
  tuned is today's tuned4, today's tuned with the wait has no old figure):
  the `training: N s` figure of `warehouse train` (kernels already compiled),
  CPU seconds too, since the machine may be shared;
* the batched simulator, `WarehouseVecEnv`: 256 warehouses × 3 robots,
  random masked actions (drawn before the clock starts), agent-steps per second;
* memory of the 64×64 / 50-robot Q-tables (one table per robot) in float32 and float64.

The old figures come from running the code at `--old-ref` (the last commit
before `warehouse/core.py`; `git archive`d into a temporary folder) in a
subprocess, on the same machine in the same run. The tl-cl rows are written as a CSV (with the
manifest beside it, `benchmarks.harness`).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from typing import Any

import numpy as np

from benchmarks.harness import ROOT, Session, machine_line, measure, parser, positive_int

OLD_SNIPPET = """
import json, sys, time
from curricula.train import train_policy
from warehouse.qlearning import FAITHFUL, QLearningConfig
out = {}
for name, hp in (("tuned", QLearningConfig()), ("faithful", FAITHFUL)):
    runs = []
    for seed in range(int(sys.argv[1])):
        c = time.process_time()
        policy, res = train_policy(strategy="tl-cl", seed=seed, hp=hp)
        runs.append((res.wall_seconds, time.process_time() - c, res.agent_steps))
    out[name] = runs
print(json.dumps(out))
"""


def old_figures(ref: str, reps: int) -> dict[str, list[list[float]]] | None:
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "warehouse", "curricula"],
                                 capture_output=True, check=False)
        if archive.returncode:
            print(f"(old core: cannot archive {ref}: {archive.stderr.decode().strip()})")
            return None
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        env = dict(os.environ, PYTHONPATH=tmp)
        done = subprocess.run([sys.executable, "-c", OLD_SNIPPET, str(reps)], env=env, capture_output=True,
                              text=True, cwd=tmp, check=False)
        if done.returncode:
            print(f"(old core failed: {done.stderr.strip()[-400:]})")
            return None
        return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


OLD_NAMES = {"tuned4": "tuned", "faithful": "faithful"}
"""The old core's configuration of each new one: the old `tuned` is today's `tuned4` (four moves;
the same transitions, checked), today's `tuned` (with the wait) has no old counterpart."""


def train_result(hp: Any, seed: int) -> Any:
    """The `TrainingResult` of one tl-cl run with `hp` and `seed` (thesis schedule, default layout)."""
    from curricula.train import train_policy

    return train_policy(strategy="tl-cl", seed=seed, hp=hp)[1]


def new_figures(reps: int) -> dict[str, list[tuple[float, float, int]]]:
    from curricula.train import train_policy
    from warehouse.qlearning import FAITHFUL, TUNED4, QLearningConfig

    out: dict[str, list[tuple[float, float, int]]] = {}
    for name, hp in (("tuned", QLearningConfig()), ("tuned4", TUNED4), ("faithful", FAITHFUL)):
        runs = measure(partial(train_result, hp), reps,
                       warmup_fn=partial(train_policy, episodes=(5, 5, 5, 5), hp=hp))  # load the kernels
        out[name] = [(res.wall_seconds, cpu, res.agent_steps) for res, cpu in zip(runs.results, runs.cpu, strict=True)]
    return out


def vec_env_rate(n_envs: int = 256, steps: int = 400) -> tuple[float, float]:
    from warehouse.vec_env import WarehouseVecEnv

    env = WarehouseVecEnv(n_envs)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs, *_ = env.step(np.zeros((n_envs, env.num_agents), np.int64))
    # Random masked actions: a random allowed move per robot, chosen from each step's masks
    # (drawn outside the clock: the figure is the simulator's).
    uniforms = rng.random((steps, n_envs, env.num_agents, 4))
    actions_time = 0.0
    wall = cpu = 0.0
    for k in range(steps):
        t = time.perf_counter()
        acts = (uniforms[k] * (obs["action_mask"] + 1e-9)).argmax(-1)
        actions_time += time.perf_counter() - t
        t, c = time.perf_counter(), time.process_time()
        obs, *_ = env.step(acts)
        wall += time.perf_counter() - t
        cpu += time.process_time() - c
    agent_steps = steps * n_envs * env.num_agents
    return agent_steps / wall, agent_steps / cpu


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.core_speed")
    ap = parser(__doc__, csv_default="out/benchmarks/core_speed.csv")
    ap.add_argument("--reps", type=positive_int, default=3)
    ap.add_argument("--old-ref", default="62e96ef", help="the commit of the pure-Python core")
    ap.add_argument("--skip-old", action="store_true", help="do not run the old core (it takes ~15 s per run)")
    args = ap.parse_args(argv)
    print(machine_line())
    new = new_figures(args.reps)
    old = None if args.skip_old else old_figures(args.old_ref, max(1, min(args.reps, 2)))
    print("\n| tl-cl, thesis schedule | new: training s (median) | new: CPU s | old: training s | old: CPU s | "
          "speed-up (CPU) | agent-steps |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for name, runs in new.items():
        wall = statistics.median(r[0] for r in runs)
        cpu = statistics.median(r[1] for r in runs)
        old_runs = old.get(OLD_NAMES[name]) if old is not None and name in OLD_NAMES else None
        if old_runs is not None:
            o_wall = statistics.median(r[0] for r in old_runs)
            o_cpu = statistics.median(r[1] for r in old_runs)
            ratio = f"{o_cpu / cpu:.1f}×"
            assert [r[2] for r in old_runs] == [r[2] for r in runs[: len(old_runs)]], "different transitions"
        else:
            o_wall = o_cpu = float("nan")
            ratio = "–"
        print(f"| {name} | {wall:.2f} | {cpu:.2f} | {o_wall:.2f} | {o_cpu:.2f} | {ratio} | {runs[0][2]:,} |")
        rows.append({"config": name, "reps": len(runs), "train_s": round(wall, 3), "cpu_s": round(cpu, 3),
                     "old_train_s": "" if old_runs is None else round(o_wall, 3),
                     "old_cpu_s": "" if old_runs is None else round(o_cpu, 3), "agent_steps": runs[0][2]})
    rate_wall, rate_cpu = vec_env_rate()
    print(f"\nWarehouseVecEnv, 256 warehouses × 3 robots, random masked actions: {rate_wall / 1e6:.2f} M "
          f"agent-steps/s wall, {rate_cpu / 1e6:.2f} M per CPU second (goal: 10 M/s; the pure-Python "
          "ParallelEnv: python -m benchmarks.env_throughput)")
    from warehouse.encoding import StateEncoding
    from warehouse.layout import generate_layout

    lay = generate_layout(64, 64, desks=10, goals=16, robots=50, humans=8, seed=0)
    n_states = StateEncoding.for_layout("cell-dest-occ4", lay).n_states
    for tables, label in ((50, "one per robot"), (1, "shared")):
        f64 = tables * n_states * 4 * 8
        print(f"64×64 / 50 robots Q-tables ({label}, {tables} × {n_states:,} states × 4): "
              f"float64 {f64 / 2**20:,.1f} MiB, float32 {f64 / 2 / 2**20:,.1f} MiB")
    written = session.write_csv(args.csv, rows, extra={
        "vec_env_agent_steps_per_s": round(rate_wall), "vec_env_agent_steps_per_cpu_s": round(rate_cpu),
        "q_tables_64x64_50_robots_states": n_states})
    if written is not None:
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
