"""Where one tick of `WarehouseEnv` goes, microsecond by microsecond, in a random-action run.

    .venv/bin/python -m benchmarks.env_floor [--setup 21x21-3] [--form flat|dict] [--infos] [--steps 20000] [--reps 3]
        [--csv out/benchmarks/env_floor.csv]

Runs `env_throughput.py`'s random-action loop (the same setup, draws and
seed; the caller builds the action dict from ``env.agents`` each tick and
resets when ``env.agents`` is empty) and clocks, per tick, with
``time.perf_counter_ns`` (the timer's own cost, measured, taken off):

* the caller's action dict (and reading ``env.agents``);
* ``env.step``, and inside it the compiled step call (`warehouse.core.step_observe_at`
  or `step_observe_flat_at`, through a wrapper; unboxing its table of the ~45 arrays
  included, `warehouse.core.step_table`; `step_observe` / `step_observe_flat`, the
  arrays one by one, under ``NUMBA_DISABLE_JIT=1``);
  the rest of the step is Python: the actions into the kernel's byte buffer, the
  tick's fresh block, the five PettingZoo dicts and the ``agents`` bookkeeping;
* ``env.reset``, and inside it `WarehouseSim.reset_with` (the human streams,
  the generator's draws read ahead, the compiled reset-and-observe call) and that call
  alone;
* then, with `timeit` (best of 15), the dict-building floor any dict-per-agent
  `ParallelEnv` pays for one, two and three live agents: the five dicts with
  values at hand, by ``dict(zip(...))`` and by literal displays.

The per-tick figures are means over a run, each piece the smallest of
`--reps` runs (1.6 of 3 robots on the floor per tick at 21x21-3); the clocks
add a little to the run they measure, so the whole loop is also printed
unclocked. Figures are printed (and the per-tick pieces written as a CSV,
the manifest beside it), never asserted; see benchmarks/README.md.
"""

from __future__ import annotations

import time
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks import env_throughput
from benchmarks.harness import Session, parser
from warehouse.env import parallel_env


def best(fn: Callable[[], Any], number: int = 20_000) -> float:
    """Nanoseconds per call, best of 15 short repeats (on a shared machine the best is the least disturbed)."""
    return min(timeit.repeat(fn, number=number, repeat=15)) / number * 1e9


class Clocked:
    """A callable that adds the time spent in `fn` to `total` (ns)."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.total = 0
        self.calls = 0

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter_ns()
        out = self.fn(*args)
        self.total += time.perf_counter_ns() - t0
        self.calls += 1
        return out


def timer_cost() -> float:
    """ns of one ``perf_counter_ns()`` pair as the clocks take it."""
    clock = time.perf_counter_ns
    return min(timeit.repeat(lambda: clock() - clock(), number=100_000, repeat=7)) / 100_000 * 1e9


def clocked_run(config: Any, actions: list[list[int]], seed: int, kwargs: dict[str, Any]) -> dict[str, float]:
    """One random-action run with clocks on every piece: µs per tick of each, and the reset count."""
    env = parallel_env(config=config, **kwargs)
    kernel = Clocked(env._step_kernel)
    env._step_kernel = kernel
    reset_kernel = Clocked(env._reset_observe)
    env._reset_observe = reset_kernel
    sim_reset = Clocked(env.sim.reset_with)
    env.sim.reset_with = sim_reset  # type: ignore[method-assign]
    index = env.agent_index
    clock = time.perf_counter_ns
    caller = stepping = resetting = resets = 0
    env.reset(seed=seed)
    sim_reset.total = reset_kernel.total = 0
    sim_reset.calls = reset_kernel.calls = 0
    for moves in actions:
        t0 = clock()
        acts = {a: moves[index[a]] for a in env.agents}
        t1 = clock()
        env.step(acts)
        t2 = clock()
        caller += t1 - t0
        stepping += t2 - t1
        if not env.agents:
            t0 = clock()
            env.reset()
            resetting += clock() - t0
            resets += 1
    ticks = len(actions)
    pair = timer_cost()

    def per_tick(total: float, clocked: int) -> float:
        return (total - clocked * pair) / ticks / 1000

    # What the kernel's wrapper costs outside its own clocks: a wrapped no-op with the same arguments.
    nop = Clocked(lambda *_: 0)
    call = (*env._step_call, env._next_block())
    extra = best(lambda: nop(*call)) - nop.total / nop.calls
    kernel_us = per_tick(kernel.total, kernel.calls)
    return {
        "caller": per_tick(caller, ticks),
        "kernel": kernel_us,
        "step": per_tick(stepping, ticks) - kernel_us - kernel.calls * extra / ticks / 1000,
        "sim": per_tick(sim_reset.total, sim_reset.calls),
        "reset_kernel": per_tick(reset_kernel.total, reset_kernel.calls),
        "reset": per_tick(resetting, resets),
        "resets": resets,
    }


def main(argv: list[str] | None = None) -> None:
    session = Session(argv, "benchmarks.env_floor")
    ap = parser(__doc__, csv_default="out/benchmarks/env_floor.csv")
    ap.add_argument("--setup", default="21x21-3", choices=[s.name for s in env_throughput.SETUPS])
    ap.add_argument("--form", default="flat", choices=("flat", "dict"))
    ap.add_argument("--infos", action="store_true", help="infos on (default: off)")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=int, default=3, help="clocked runs; each piece's smallest figure is kept")
    args = ap.parse_args(argv)
    config = {s.name: s for s in env_throughput.SETUPS}[args.setup].build()
    actions = env_throughput.random_actions(config.n_robots, args.steps, args.seed)
    kwargs = {"observation": args.form, "infos": args.infos}

    # The whole loop, unclocked, as env_throughput.py runs it (best of 3, CPU time).
    whole = []
    for _ in range(3):
        t0 = time.process_time()
        agent_steps, _, _ = env_throughput.run_env(config, actions, args.seed, kwargs)
        whole.append((time.process_time() - t0) * 1e9 / args.steps)

    runs = [clocked_run(config, actions, args.seed, kwargs) for _ in range(args.reps)]
    ticks, resets = len(actions), runs[0]["resets"]
    # Each piece's least disturbed run (they are the same episodes every time).
    piece = {key: min(run[key] for run in runs) for key in runs[0]}
    caller_us, kernel_us, step_us = piece["caller"], piece["kernel"], piece["step"]
    sim_us, rk_us, reset_us = piece["sim"], piece["reset_kernel"], piece["reset"]
    print(f"{args.setup}, ParallelEnv(observation={args.form!r}, infos={args.infos}); {ticks:,} random-action ticks, "
          f"{agent_steps / ticks:.2f} robots on the floor per tick, {resets:,} resets; µs per tick")
    rows = [
        ("the caller's action dict (and env.agents)", caller_us),
        ("step: the compiled call (unboxing included)", kernel_us),
        ("step: the Python around it (actions in, block, five dicts, agents)", step_us),
        ("reset: WarehouseSim.reset_with but its compiled call", sim_us - rk_us),
        ("reset: the compiled reset-and-observe call", rk_us),
        ("reset: the env's Python (agents, dicts)", reset_us - sim_us),
    ]
    for label, us in rows:
        print(f"  {label:<68} {us:6.2f}")
    print(f"  {'sum':<68} {sum(us for _, us in rows):6.2f}")
    print(f"  {'the whole loop unclocked (CPU time, best of 3)':<68} {min(whole) / 1000:6.2f}"
          f"  -> {agent_steps / ticks / min(whole) * 1e9:,.0f} agent-steps/s")
    print(f"  per reset: {reset_us * ticks / max(resets, 1):.1f} µs (sim {sim_us * ticks / max(resets, 1):.1f}, "
          f"compiled call {rk_us * ticks / max(resets, 1):.1f})")

    print("floor of any dict-per-agent ParallelEnv, ns (best of 15):")
    floors = {}
    for n in (1, 2, 3):
        floors[n] = (best(five_dicts(n, literal=False)), best(five_dicts(n)))
        print(f"  {n} agent(s), the five dicts, values at hand: "
              f"dict(zip(...)) {floors[n][0]:5.0f}, literal displays {floors[n][1]:5.0f}")
    table = [{"piece": label, "us_per_tick": round(us, 4)} for label, us in rows]
    table.append({"piece": "the whole loop unclocked (CPU time, best of 3)", "us_per_tick": round(min(whole) / 1000, 4)})
    written = session.write_csv(args.csv, table, ("piece", "us_per_tick"), extra={
        "setup": args.setup, "form": args.form, "infos": args.infos, "ticks": ticks, "resets": resets,
        "robots_on_floor_per_tick": round(agent_steps / ticks, 4),
        "five_dicts_ns": {f"{n}_agents": {"dict_zip": round(z), "literal": round(lit)} for n, (z, lit) in floors.items()}})
    if written is not None:
        print(f"wrote {written}")


def five_dicts(n: int, literal: bool = True) -> Callable[[], Any]:
    """Building PettingZoo's five dicts for `n` agents from values at hand (rows of a block for the
    observations, empty infos), by literal displays or by ``dict(zip(...))``."""
    live = [f"robot_{i}" for i in range(n)]
    rows = list(np.zeros((n, 122), np.float32))
    rewards = [0.0] * n
    false = [False] * n
    if not literal:
        return lambda: (dict(zip(live, rows, strict=False)), dict(zip(live, rewards, strict=False)),
                        dict(zip(live, false, strict=False)), dict.fromkeys(live, False), {a: {} for a in live})
    a, r = live, rows
    if n == 1:
        return lambda: ({a[0]: r[0]}, {a[0]: 0.0}, {a[0]: False}, {a[0]: False}, {a[0]: {}})
    if n == 2:
        return lambda: ({a[0]: r[0], a[1]: r[1]}, {a[0]: 0.0, a[1]: 0.0}, {a[0]: False, a[1]: False},
                        {a[0]: False, a[1]: False}, {a[0]: {}, a[1]: {}})
    return lambda: ({a[0]: r[0], a[1]: r[1], a[2]: r[2]}, {a[0]: 0.0, a[1]: 0.0, a[2]: 0.0},
                    {a[0]: False, a[1]: False, a[2]: False}, {a[0]: False, a[1]: False, a[2]: False},
                    {a[0]: {}, a[1]: {}, a[2]: {}})

if __name__ == "__main__":
    main()
