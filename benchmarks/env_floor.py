"""What one `WarehouseEnv.step` costs, piece by piece, against the cost of PettingZoo's dicts alone.

    .venv/bin/python benchmarks/env_floor.py [--robots 3] [--live 2] [--number 200000]

For `--live` robots on the floor of the default 21x21 warehouse (stage 4,
`--robots` robots, two humans), `timeit` (best of 15 short repeats) of:

* the env's own pieces: the compiled step-and-observe call
  (`warehouse.core.step_observe`), the two fresh view and mask blocks, the
  rows handed out as per-agent arrays, and the Python that builds the five
  dicts (observations with their state and two arrays, rewards,
  terminations, truncations, infos);
* the floor any dict-per-agent `ParallelEnv` pays whatever its core: the
  five dicts with constant values already at hand (``dict(zip(...))``,
  ``dict.fromkeys``, one small dict per agent for the observation and one for
  the info), and the action dict a caller builds;
* `WarehouseEnv.step` and `WarehouseEnv.reset` in a random-action run as
  `env_throughput.py`'s (default 21x21 layout, `--robots` robots, resets
  every few dozen ticks), per tick and per reset.

Figures are printed, never asserted; see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from warehouse.env import WarehouseEnv, _observations  # noqa: E402
from warehouse.sim import WarehouseConfig  # noqa: E402


def best(fn: Callable[[], Any], number: int) -> float:
    """Nanoseconds per call, best of 15 short repeats (on a shared machine the best is the least disturbed)."""
    return min(timeit.repeat(fn, number=number, repeat=15)) / number * 1e9


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--live", type=int, default=2, help="robots on the floor (random-action runs average 1.6 of 3)")
    ap.add_argument("--number", type=int, default=20_000, help="calls per repeat")
    args = ap.parse_args(argv)
    env = WarehouseEnv(WarehouseConfig(stage=4, robots=args.robots, humans=2))
    env.reset(seed=0)
    live, n = env.agents[: args.live], args.live
    sim = env.sim

    rng = np.random.default_rng(0)
    views = np.empty(env._view_shapes[n], np.int8)
    masks = np.empty(env._mask_shapes[n], np.int8)
    env._move_bytes[:n] = bytes(n)
    step_args = (*sim._step_args, *env._step_tail, masks, views)

    def kernel() -> None:
        """One tick and `n` observation rows (the robots soon leave the floor; the rows stay)."""
        env._count[0] = n
        sim.state.t[0] = 0
        env._step_observe(*step_args)

    rows = env._cuts[n][0].tolist()
    rewards = env._cuts[n][1].tolist()
    gone = env._cuts[n][2].tolist()
    view_rows, mask_rows = list(views), list(masks)
    states = [r[0] for r in rows]
    actions = {a: int(rng.integers(4)) for a in live}
    index = env.agent_index
    moves = [0] * args.robots

    pieces: list[tuple[str, Callable[[], Any]]] = [
        ("compiled step + observe (one call)", kernel),
        ("two fresh blocks (np.empty)", lambda: (np.empty(env._view_shapes[n], np.int8),
                                                 np.empty(env._mask_shapes[n], np.int8))),
        ("per-agent arrays (2 row views each)", lambda: (list(views), list(masks))),
        ("rows to Python (3 tolist)", lambda: (env._cuts[n][0].tolist(), env._cuts[n][1].tolist(),
                                               env._cuts[n][2].tolist())),
        ("actions into the kernel's buffer", lambda: env._move_bytes.__setitem__(
            slice(0, n), [actions[a] for a in live])),
        ("observation dicts (env's code)", lambda: _observations(
            live, rows, views, masks)),
        ("info dicts (env's code)", lambda: env._infos(live, rows, False)),
    ]
    floor: list[tuple[str, Callable[[], Any]]] = [
        ("five dicts, constant values, empty infos", lambda: (
            {a: {"state": s, "local_view": v, "action_mask": m}
             for a, s, v, m in zip(live, states, view_rows, mask_rows, strict=True)},
            dict(zip(live, rewards, strict=True)), dict(zip(live, gone, strict=True)),
            dict.fromkeys(live, False), {a: {} for a in live})),
        ("the caller's action dict", lambda: {a: moves[index[a]] for a in live}),
    ]

    print(f"{n} of {args.robots} robots on the floor, default 21x21 layout, stage 4; ns per call, best of 15")
    for label, fn in pieces:
        print(f"  {label:<44} {best(fn, args.number):8.0f}")
    print("floor of any dict-per-agent ParallelEnv:")
    for label, fn in floor:
        print(f"  {label:<44} {best(fn, args.number):8.0f}")
    run = WarehouseEnv(WarehouseConfig(stage=4, robots=args.robots, humans=2))
    draws = np.random.default_rng([2, 0]).integers(0, 4, size=(20_000, args.robots)).tolist()
    clock = time.perf_counter_ns
    stepping = resetting = resets = agent_steps = 0
    run.reset(seed=0)
    for moves in draws:
        acts = {a: moves[index[a]] for a in run.agents}
        agent_steps += len(acts)
        t0 = clock()
        run.step(acts)
        stepping += clock() - t0
        if not run.agents:
            t0 = clock()
            run.reset()
            resetting += clock() - t0
            resets += 1
    ticks = len(draws)
    print(f"random-action run, {ticks:,} ticks, {agent_steps / ticks:.2f} robots on the floor per tick:")
    print(f"  {'WarehouseEnv.step, per tick':<44} {stepping / ticks:8.0f}")
    print(f"  {'WarehouseEnv.reset, per reset':<44} {resetting / max(resets, 1):8.0f}  "
          f"({resets:,} resets, {resetting / ticks:.0f} per tick)")
    print(f"  {'  of which WarehouseSim.reset':<44} {best(run.sim.reset, max(args.number // 20, 1)):8.0f}")


if __name__ == "__main__":
    main()
