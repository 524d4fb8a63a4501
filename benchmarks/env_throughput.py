"""Environment throughput: random-action agent-steps per second, core `WarehouseSim` vs the PettingZoo adapter.

    .venv/bin/python -m benchmarks.env_throughput [--steps 20000] [--reps 3] [--seed 0] [--json] [--csv PATH]
    .venv/bin/python -m benchmarks.env_throughput --policy masked-random
    .venv/bin/python -m benchmarks.env_throughput --flat       # also the flat-observation env, infos off
    .venv/bin/python -m benchmarks.env_throughput --profile 64x64-256   # cProfile of the core loop

Stage 4, resets included in the clock. An agent-step is one step of one robot
still on the floor, counted from the live robots before every step, not from
robots × steps. Core and adapter are fed the same seed and the same draws, so
they play the same episodes; the adapter overhead is the extra time per
agent-step. The median of `--reps` runs is printed, and written as a CSV
(one row per configuration and kind, the manifest beside it; not with
``--json``, which prints one JSON document for `benchmarks.peers`). Figures
are printed, never asserted; see benchmarks/README.md.

Two policies (`--policy`):

* ``random`` (the default, the issue's measure): uniformly random actions
  drawn in advance, outside the clock, from one seeded generator. Random
  robots crash fast in stage 4 (a crash removes the robot), so few are on
  the floor per tick.
* ``masked-random``: each live robot picks uniformly among the moves its
  action mask allows (``obs["action_mask"]`` for the env,
  `WarehouseSim.static_mask` for the core), from uniforms drawn in advance;
  no walls or shelves are hit, so robots stay on the floor far longer (they
  still crash into each other and into humans). Closer to POGEMA, whose
  agents never leave on a collision. Picking the move is inside the clock
  for both, a few tenths of a microsecond per robot.
"""

from __future__ import annotations

import cProfile
import itertools
import json
import platform
import pstats
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmarks.harness import Session, parser
from warehouse.layout import FREE, ROBOT, Layout, default_layout, generate_layout, parse_layout
from warehouse.sim import WarehouseConfig, WarehouseSim


def spread_layout(width: int, height: int, robots: int, *, desks: int, goals: int, humans: int, seed: int) -> Layout:
    """A `generate_layout` warehouse with `robots` start cells spread over random free floor.

    `generate_layout` lines robot starts up along row 1, so more robots than
    columns do not fit; here its one start cell is cleared and ``R`` cells are
    written on distinct random ``.`` cells instead (never a desk, goal, human
    start or shelf), seeded.
    """
    base = generate_layout(width, height, desks=desks, goals=goals, robots=1, humans=humans, seed=seed)
    grid = [list(row.replace(ROBOT, FREE)) for row in base.text.splitlines()]
    floor = [(r, c) for r, row in enumerate(grid) for c, ch in enumerate(row) if ch == FREE]
    if len(floor) < robots:
        raise ValueError(f"no room for {robots} robots on a {width}x{height} layout")
    rng = np.random.default_rng(seed)
    for k in np.sort(rng.choice(len(floor), size=robots, replace=False)):
        r, c = floor[int(k)]
        grid[r][c] = ROBOT
    return parse_layout("\n".join("".join(row) for row in grid), name=f"spread-{width}x{height}-{robots}r-s{seed}")


@dataclass(frozen=True)
class Setup:
    name: str
    """Label, also the key the peers benchmark matches on."""
    build: Callable[[], WarehouseConfig]


SETUPS = (
    Setup("21x21-3", lambda: WarehouseConfig(layout=default_layout(), stage=4, robots=3, humans=2)),
    Setup(
        "21x21-32",
        lambda: WarehouseConfig(
            layout=spread_layout(21, 21, 32, desks=3, goals=3, humans=2, seed=0), stage=4, robots=32, humans=2
        ),
    ),
    Setup(
        "64x64-256",
        lambda: WarehouseConfig(
            layout=spread_layout(64, 64, 256, desks=8, goals=8, humans=8, seed=0), stage=4, robots=256, humans=8
        ),
    ),
)


def random_actions(n_robots: int, steps: int, seed: int) -> list[list[int]]:
    rng = np.random.default_rng([2, seed])
    actions: list[list[int]] = rng.integers(0, 4, size=(steps, n_robots)).tolist()
    return actions


# The moves an action mask allows (all four when it allows none), by mask as a tuple and as bytes.
ALLOWED: dict[tuple[int, ...], tuple[int, ...]] = {
    mask: tuple(a for a in range(4) if mask[a]) or (0, 1, 2, 3) for mask in itertools.product((0, 1), repeat=4)
}
ALLOWED_BY_BYTES = {bytes(mask): moves for mask, moves in ALLOWED.items()}


def masked_draws(n_robots: int, steps: int, seed: int) -> list[list[float]]:
    """Uniforms in [0, 1), one per robot and tick: the masked-random policy's randomness."""
    rng = np.random.default_rng([3, seed])
    draws: list[list[float]] = rng.random((steps, n_robots)).tolist()
    return draws


def run_core(config: WarehouseConfig, actions: list[list[int]], seed: int) -> tuple[int, int, float]:
    """(agent-steps, episodes, seconds) of stepping the bare simulation."""
    sim = WarehouseSim(config)
    agent_steps = 0
    episodes = 1
    t0 = time.perf_counter()
    sim.reset(seed=seed)
    for moves in actions:
        agent_steps += int(sim.state.active.sum())
        sim.step(moves)
        if sim.done:
            sim.reset()
            episodes += 1
    return agent_steps, episodes, time.perf_counter() - t0


FLAT = {"observation": "flat", "infos": False}
"""The ``env_flat`` rows' env: flat observations, no info entries beyond the action mask (what a
deep-RL pipeline asks for)."""


def run_env(config: WarehouseConfig, actions: list[list[int]], seed: int,
            env_kwargs: dict[str, Any] | None = None) -> tuple[int, int, float]:
    """(agent-steps, episodes, seconds) of stepping the PettingZoo `ParallelEnv` (made with `env_kwargs`)."""
    from warehouse.env import parallel_env

    env = parallel_env(config=config, **(env_kwargs or {}))
    index = env.agent_index
    agent_steps = 0
    episodes = 1
    t0 = time.perf_counter()
    env.reset(seed=seed)
    for moves in actions:
        agents = env.agents
        agent_steps += len(agents)
        env.step({a: moves[index[a]] for a in agents})
        if not env.agents:
            env.reset()
            episodes += 1
    return agent_steps, episodes, time.perf_counter() - t0


def run_core_masked(config: WarehouseConfig, draws: list[list[float]], seed: int) -> tuple[int, int, float]:
    """`run_core` with the masked-random policy: each live robot picks among its static mask's moves."""
    sim = WarehouseSim(config)
    n = sim.n_robots
    agent_steps = 0
    episodes = 1
    t0 = time.perf_counter()
    sim.reset(seed=seed)
    for u in draws:
        active = sim.active
        moves = [0] * n
        live = 0
        for i in range(n):
            if active[i]:
                live += 1
                allowed = ALLOWED[tuple(sim.static_mask(i))]
                moves[i] = allowed[int(u[i] * len(allowed))]
        agent_steps += live
        sim.step(moves)
        if sim.done:
            sim.reset()
            episodes += 1
    return agent_steps, episodes, time.perf_counter() - t0


def run_env_masked(config: WarehouseConfig, draws: list[list[float]], seed: int,
                   env_kwargs: dict[str, Any] | None = None) -> tuple[int, int, float]:
    """`run_env` with the masked-random policy, reading each robot's action mask (``obs["action_mask"]``,
    or ``infos[agent]["action_mask"]`` with flat observations)."""
    from warehouse.env import parallel_env

    env = parallel_env(config=config, **(env_kwargs or {}))
    flat = env.observation == "flat"
    index = env.agent_index
    agent_steps = 0
    episodes = 1
    t0 = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    for u in draws:
        agents = env.agents
        agent_steps += len(agents)
        actions = {}
        for a in agents:
            mask = infos[a]["action_mask"] if flat else obs[a]["action_mask"]
            allowed = ALLOWED_BY_BYTES[mask.tobytes()]
            actions[a] = allowed[int(u[index[a]] * len(allowed))]
        obs, _, _, _, infos = env.step(actions)
        if not env.agents:
            obs, infos = env.reset()
            episodes += 1
    return agent_steps, episodes, time.perf_counter() - t0


RUNNERS: dict[str, tuple[Callable[..., tuple[int, int, float]], Callable[..., tuple[int, int, float]]]] = {
    "random": (run_core, run_env),
    "masked-random": (run_core_masked, run_env_masked),
}


def draws_for(policy: str, n_robots: int, steps: int, seed: int) -> list[list[int]] | list[list[float]]:
    """What the policy's runners are fed: actions (random) or uniforms (masked-random)."""
    return random_actions(n_robots, steps, seed) if policy == "random" else masked_draws(n_robots, steps, seed)


def env_available() -> str | None:
    """None if `warehouse.env.parallel_env` imports, else why not."""
    try:
        from warehouse.env import parallel_env  # noqa: F401
    except Exception as exc:  # the module is written concurrently; any import failure skips its row
        return f"{type(exc).__name__}: {exc}"
    return None


def measure(setup: Setup, steps: int, reps: int, seed: int, with_env: bool, policy: str = "random",
            flat: bool = False) -> dict[str, Any]:
    config = setup.build()
    actions = draws_for(policy, config.n_robots, steps, seed)
    row: dict[str, Any] = {
        "name": setup.name,
        "grid": f"{config.layout.height}x{config.layout.width}",
        "robots": config.n_robots,
        "humans": config.n_humans,
        "steps": steps,
        "policy": policy,
    }
    core_runner, env_runner = RUNNERS[policy]
    runners: list[tuple[str, Callable[..., tuple[int, int, float]], dict[str, Any]]] = [("core", core_runner, {})]
    if with_env:
        runners.append(("env", env_runner, {}))
        if flat:
            runners.append(("env_flat", env_runner, {"env_kwargs": FLAT}))
    results_by_label: dict[str, list[tuple[int, int, float]]] = {label: [] for label, _, _ in runners}
    # Core and env runs alternate, so that a busy spell on a shared machine hits both alike.
    for _ in range(reps):
        for label, runner, kwargs in runners:
            results_by_label[label].append(runner(config, actions, seed, **kwargs))
    for label, _, _ in runners:
        results = results_by_label[label]
        agent_steps, episodes, _ = results[0]
        seconds = statistics.median(r[2] for r in results)
        row[label] = {
            "agent_steps": agent_steps,
            "episodes": episodes,
            "seconds": seconds,
            "agent_steps_per_s": agent_steps / seconds,
            "steps_per_s": steps / seconds,
            "live_per_tick": agent_steps / steps,
        }
    if with_env:
        core, env = row["core"], row["env"]
        row["same_episodes"] = core["agent_steps"] == env["agent_steps"] and core["episodes"] == env["episodes"]
        row["adapter_overhead"] = core["agent_steps_per_s"] / env["agent_steps_per_s"] - 1.0
    return row


CSV_FIELDS = ("config", "policy", "kind", "grid", "robots", "humans", "steps", "episodes", "agent_steps",
              "live_per_tick", "seconds", "agent_steps_per_s", "steps_per_s", "adapter_overhead")
"""Columns of the CSV: one row per configuration and kind (``core``, ``env``, ``env_flat``)."""


def csv_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """`measure`'s rows flattened for the CSV: one per configuration and kind of run."""
    out = []
    for row in rows:
        for kind in ("core", "env", "env_flat"):
            if kind not in row:
                continue
            r = row[kind]
            out.append({"config": row["name"], "policy": row["policy"], "kind": kind, "grid": row["grid"],
                        "robots": row["robots"], "humans": row["humans"], "steps": row["steps"],
                        "episodes": r["episodes"], "agent_steps": r["agent_steps"],
                        "live_per_tick": round(r["live_per_tick"], 3), "seconds": round(r["seconds"], 4),
                        "agent_steps_per_s": round(r["agent_steps_per_s"]), "steps_per_s": round(r["steps_per_s"]),
                        "adapter_overhead": round(row["adapter_overhead"], 4) if kind == "env" else ""})
    return out


def print_table(rows: list[dict[str, Any]], env_skipped: str | None) -> None:
    print(f"{'config':<10} {'grid':>6} {'robots':>6} {'humans':>6} {'episodes':>8} {'agent-steps':>11} "
          f"{'live/tick':>9} {'core a-s/s':>11} {'env a-s/s':>11} {'adapter':>8}")
    for row in rows:
        core = row["core"]
        env = row.get("env")
        env_rate = f"{env['agent_steps_per_s']:>11,.0f}" if env else f"{'skipped':>11}"
        overhead = f"{100 * row['adapter_overhead']:>7.1f}%" if env else f"{'-':>8}"
        print(f"{row['name']:<10} {row['grid']:>6} {row['robots']:>6} {row['humans']:>6} {core['episodes']:>8,} "
              f"{core['agent_steps']:>11,} {core['live_per_tick']:>9.1f} {core['agent_steps_per_s']:>11,.0f} "
              f"{env_rate} {overhead}")
        if "env_flat" in row:
            print(f"  {'':<8} ParallelEnv(observation='flat', infos=False): "
                  f"{row['env_flat']['agent_steps_per_s']:,.0f} agent-steps/s")
        if env and not row["same_episodes"]:
            print(f"  note: core and env played different episodes ({core['agent_steps']} vs {env['agent_steps']} agent-steps)")
    if env_skipped:
        print(f"ParallelEnv rows skipped: warehouse.env is not importable ({env_skipped})")


def profile(setup: Setup, steps: int, seed: int, top: int, policy: str = "random") -> None:
    config = setup.build()
    actions = draws_for(policy, config.n_robots, steps, seed)
    core_runner, env_runner = RUNNERS[policy]
    prof = cProfile.Profile()
    prof.enable()
    core_runner(config, actions, seed)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)
    if env_available() is None:
        prof = cProfile.Profile()
        prof.enable()
        env_runner(config, actions, seed)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv: list[str] | None = None) -> None:
    session = Session(argv, "benchmarks.env_throughput")
    ap = parser(__doc__, csv_default="out/benchmarks/env_throughput.csv")
    ap.add_argument("--steps", type=int, default=20_000, help="env steps (ticks) per configuration and run")
    ap.add_argument("--reps", type=int, default=3, help="runs per measurement; the median time is reported")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", choices=tuple(RUNNERS), default="random",
                    help="random: uniform actions (default); masked-random: uniform among the action mask's moves")
    ap.add_argument("--only", nargs="*", default=None, help="configuration names to run (default: all)")
    ap.add_argument("--flat", action="store_true",
                    help="also time the env with observation='flat', infos=False (rows 'env_flat')")
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of the table")
    ap.add_argument("--profile", metavar="CONFIG", help="cProfile the core (and env) loop of one configuration")
    ap.add_argument("--top", type=int, default=25, help="functions shown by --profile")
    args = ap.parse_args(argv)
    by_name = {s.name: s for s in SETUPS}
    if args.profile:
        profile(by_name[args.profile], args.steps, args.seed, args.top, args.policy)
        return
    chosen = [by_name[n] for n in args.only] if args.only else list(SETUPS)
    skipped = env_available()
    rows = [measure(s, args.steps, args.reps, args.seed, with_env=skipped is None, policy=args.policy, flat=args.flat)
            for s in chosen]
    if args.json:
        print(json.dumps({"python": platform.python_version(), "policy": args.policy, "env_skipped": skipped,
                          "rows": rows}))
        return
    print(f"python {platform.python_version()} on {platform.machine()}; {args.steps:,} {args.policy}-policy steps "
          f"per run, median of {args.reps}, stage 4, resets included")
    print_table(rows, skipped)
    written = session.write_csv(args.csv, csv_rows(rows), CSV_FIELDS, extra={"env_skipped": skipped})
    if written is not None:
        print(f"wrote {written}")


if __name__ == "__main__":
    main()
