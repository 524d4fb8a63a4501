"""The ceiling of the safety goal: how far from people the same deliveries could keep, knowing every walk.

The trade-off study's safety goal asks a priority set to raise the fleet's mean distance to the nearest human
(over the robot-ticks) by 30 % over the ``length`` set at no more than 10 % of its throughput. This study asks
what the best conceivable planner could do with the same deliveries. It runs the study's fleet with the
``length`` set (`priority_tradeoff.measure`, the same layouts, planners, seeds and ticks) and records, tick by
tick, every robot's cell and task, and every person's cell. Each robot's ticks are cut into trips wherever one of
its legs ends (it picks up at a desk, delivers at a goal, comes home). For a trip
from cell ``a`` at tick ``t0`` to cell ``b`` at tick ``t1``, dynamic programming over space and time gives
``V(T)``: the largest sum, over the ticks ``t0+1 .. t0+T``, of the distance from the robot to its nearest
human (the people where they were at those ticks) of any four-connected path with waits from ``a`` to ``b``
in exactly ``T`` ticks, for every ``T`` from the shortest path up to `CAP` times the trip's own time.

The ceiling at a share ``f`` of the throughput kept: the largest mean distance over the robot-ticks of the
run (the ticks outside trips as they were) when the trips may take ``1/f`` of the run's robot-ticks between
them, that extra time spread over the trips however raises the mean most. It is the Lagrangian dual of that
allocation, so an upper bound within the model. The model is generous to the planner: the other robots never
get in the way, the people walk as they did (in the run they step around robots), and each trip starts when
it did. The run goes on `TAIL` times `--ticks` ticks past the measured ones so that trips late in the run have
people's positions to take longer over; the mean itself is over the measured ticks, as in the study.

Beside the ceiling, the same trips by a robot without foresight (`replanned`): each tick it takes the first
move of the path that would keep farthest from the people if they stayed where they are now, in exactly the
ticks its trip has left, the trips given the time of the ceiling at 90 % spread in proportion to their own
(no other robot in the way either). It is no bound, but a router a planner could run: what knowing where
people are now, and budgeting each trip's time, gives.

Writes ``bound.csv`` (per layout, planner and seed: the fleet's mean, the ceilings at `KEPT`, the most
throughput that could be kept at +30 %, and the robot without foresight at 90 %), ``bound.png`` (the ceiling
against the throughput kept) and ``manifest.json`` to ``--out``.

Run: ``python -m experiments.human_distance_bound --out docs/results/priority_tradeoff/bound``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from experiments.priority_tradeoff import (
    fleet_study_options,
    fleet_study_setup,
    measure,
    priority_sets,
    write_study,
)
from warehouse.planners.detour import human_field, leg_values, wait_moves

CAP = 4.0
"""A trip may take up to this many times its own time in the model."""
TAIL = 2.0
"""The run is recorded for this many times ``--ticks`` ticks more (people's positions for longer trips)."""
KEPT = (1.0, 0.9, 0.8, 0.5)
"""Shares of the throughput kept at which the ceiling is reported (0.9: the goal's 10 % cost)."""
GOAL = 1.3
"""The safety goal: the mean distance to the nearest human 30 % above the ``length`` set's."""
COLUMNS = ("layout", "planner", "set", "seed", "ticks", "robots", "humans", "trips", "human_distance_mean",
           *(f"ceiling_kept_{k:g}" for k in KEPT), "kept_at_goal", "without_foresight_kept_0.9")


@dataclass(frozen=True)
class Record:
    """A run tick by tick: cells (ticks + 1, robots), task keys (ticks + 1, robots), people (ticks + 1, humans)."""

    cells: np.ndarray
    keys: list[list[tuple[int, str]]]
    humans: np.ndarray


def record(layout: Any, planner: str, label: str, seed: int, ticks: int) -> Record:
    """The study's fleet with set `label` for `ticks` ticks (and the tick before the first), recorded."""
    cells: list[list[int]] = []
    keys: list[list[tuple[int, str]]] = []
    humans: list[list[int]] = []

    def observe(sim: Any) -> None:
        cells.append([r.cell for r in sim.robots])
        keys.append([(r.task.id, r.task.status) if r.task is not None else (-1, "idle") for r in sim.robots])
        humans.append(list(sim.humans))

    measure(layout, None, planner, ticks, seed, priority_sets()[label], observe=observe)
    return Record(np.array(cells, np.int64), keys, np.array(humans, np.int64).reshape(len(humans), -1))


def distance_fields(layout: Any, humans: np.ndarray) -> np.ndarray:
    """(ticks, cells): each cell's Euclidean distance (between cell centres) to the nearest human at each tick
    (`warehouse.planners.detour.human_field`)."""
    out = np.empty((humans.shape[0], layout.n_cells))
    for t in range(humans.shape[0]):
        out[t] = human_field(layout, humans[t])
    return out


LEGS = ("picking", "delivering", "returning")
"""The task statuses of a robot on its way somewhere (to the desk, the goal, home); a leg ends on arrival."""


def trips(rec: Record, ticks: int) -> list[tuple[int, int, int]]:
    """(robot, t0, t1): the robot's stretches between the ends of its legs (it arrived at a desk, a goal or its
    home desk, or gave the task up), the last ending by tick `ticks`."""
    out: list[tuple[int, int, int]] = []
    for r in range(rec.cells.shape[1]):
        cuts = [t for t in range(1, ticks + 1)
                if rec.keys[t][r] != rec.keys[t - 1][r] and rec.keys[t - 1][r][1] in LEGS]
        out.extend((r, a, b) for a, b in zip(cuts, cuts[1:], strict=False))
    return out


def trip_values(moves: np.ndarray, field: np.ndarray, t0: int, start: int, end: int, horizon: int) -> np.ndarray:
    """V(T) for T = 0 .. `horizon`: the largest sum over ticks t0+1 .. t0+T of `field` along a path from `start`
    (at t0) to `end` (at t0+T) through `moves` ((cells, 5) incoming cells, the sentinel ``cells`` for none);
    -inf where no path takes T ticks."""
    n = field.shape[1]
    best = np.full(n + 1, -np.inf)
    best[start] = 0.0
    out = np.full(horizon + 1, -np.inf)
    out[0] = 0.0 if start == end else -np.inf
    for t in range(1, horizon + 1):
        best[:n] = best[moves].max(axis=1) + field[t0 + t]
        out[t] = best[end]
    return out


def replanned(moves: np.ndarray, field: np.ndarray, t0: int, start: int, end: int, ticks: int) -> float:
    """The sum over ticks t0+1 .. t0+`ticks` of `field` along the path of a robot without foresight: each tick it
    takes the first move of the path from its cell to `end` in exactly the ticks left that would keep farthest
    from the people if they stayed where they are now (`field` at that tick), and moves on (the other robots
    never in the way). `moves` as `trip_values` (on the grid a cell's moves out are its moves in)."""
    got = float(_replanned(moves, np.ascontiguousarray(field, dtype=np.float64), t0, start, end, ticks))
    if np.isnan(got):
        raise ValueError(f"no path from {start} to {end} in {ticks} ticks")
    return got


@njit(cache=True)
def _replanned(moves: np.ndarray, field: np.ndarray, t0: int, start: int, end: int,
               ticks: int) -> float:  # pragma: no cover - compiled
    n = field.shape[1]
    cell, total = start, 0.0
    for left in range(ticks, 0, -1):
        now = field[t0 + ticks - left]
        value = leg_values(moves, now, end, left - 1, False)
        best, pick = -np.inf, cell
        for k in range(moves.shape[1]):
            y = moves[cell, k]
            if y < n and now[y] + value[y] > best:
                best, pick = now[y] + value[y], y
        cell = pick
        total += field[t0 + ticks - left + 1, cell]
    if cell != end:
        return np.nan
    return total


def ceiling(values: list[np.ndarray], rest_sum: float, rest_ticks: int, budget: float) -> float:
    """The largest (rest_sum + sum V_i(T_i)) / (rest_ticks + sum T_i) over T_i with sum T_i <= budget, bounded above
    by the Lagrangian dual (exact up to the duality gap of the allocation); `values` as `trip_values`."""
    width = max(v.shape[0] for v in values)
    table = np.full((len(values), width), -np.inf)
    for i, v in enumerate(values):
        table[i, :v.shape[0]] = v
    t = np.arange(width, dtype=float)
    top = float(np.nanmax(np.where(np.isfinite(table), table, np.nan)[:, 1:] / t[None, 1:])) + 1.0

    def dual(rho: float) -> float:
        def g(lam: float) -> float:
            return float((table - (rho + lam) * t[None, :]).max(axis=1).sum() + lam * budget)

        lo, hi = 0.0, top
        for _ in range(80):
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if g(m1) <= g(m2):
                hi = m2
            else:
                lo = m1
        return min(g(0.0), g(lo), g(top)) - (rho * rest_ticks - rest_sum)

    lo, hi = 0.0, top
    for _ in range(60):
        mid = (lo + hi) / 2
        if dual(mid) >= 0:
            lo = mid
        else:
            hi = mid
    return lo


def run_one(layout_name: str, planner: str, seed: int, ticks: int, label: str = "length") -> dict[str, Any]:
    from warehouse.layout import resolve_layout

    layout = resolve_layout(layout_name)
    horizon = ticks + int(TAIL * ticks)
    rec = record(layout, planner, label, seed, horizon)
    field = distance_fields(layout, rec.humans)
    n_robots = rec.cells.shape[1]
    seen = field[np.arange(ticks + 1)[:, None], rec.cells[:ticks + 1]]
    moves = wait_moves(layout, np.unique(rec.cells))  # on the grid the moves in are the moves out
    values, covered = [], np.zeros((ticks + 1, n_robots), bool)
    runs = trips(rec, ticks)
    for r, t0, t1 in runs:
        span = min(int(CAP * (t1 - t0)), horizon - t0)
        values.append(trip_values(moves, field, t0, int(rec.cells[t0, r]), int(rec.cells[t1, r]), span))
        covered[t0 + 1:t1 + 1, r] = True
    total = (ticks + 1) * n_robots
    rest_ticks = int((~covered).sum())
    rest_sum = float(seen[~covered].sum())
    row: dict[str, Any] = {"layout": layout_name, "planner": planner, "set": label, "seed": seed, "ticks": ticks,
                           "robots": n_robots, "humans": rec.humans.shape[1], "trips": len(values),
                           "human_distance_mean": float(seen.mean())}
    if not values:
        return row
    goal = GOAL * float(seen.mean())

    def at(kept: float) -> float:  # the ceiling with the throughput share `kept`
        return ceiling(values, rest_sum, rest_ticks, total / kept - rest_ticks)

    for k in KEPT:
        row[f"ceiling_kept_{k:g}"] = at(k)
    # The most throughput kept at the goal: the ceiling falls as the share rises, so bisect between 0.05 and 1.
    if row["ceiling_kept_1"] >= goal:
        row["kept_at_goal"] = 1.0
    elif at(0.05) < goal:
        row["kept_at_goal"] = 0.0
    else:
        lo, hi = 0.05, 1.0
        for _ in range(20):
            mid = (lo + hi) / 2
            if at(mid) >= goal:
                lo = mid
            else:
                hi = mid
        row["kept_at_goal"] = lo
    own = [t1 - t0 for _r, t0, t1 in runs]
    stretch = (total / 0.9 - rest_ticks) / sum(own)
    got, spent = 0.0, 0
    for (r, t0, t1), d in zip(runs, own, strict=True):
        budget = min(max(d, round(d * stretch)), horizon - t0)
        got += replanned(moves, field, t0, int(rec.cells[t0, r]), int(rec.cells[t1, r]), budget)
        spent += budget
    row["without_foresight_kept_0.9"] = (rest_sum + got) / (rest_ticks + spent)
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Per layout and planner, the seeds' mean ceiling ÷ the fleet's mean distance against the throughput kept."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["layout"], r["planner"]), []).append(r)
    for (name, planner), group in groups.items():
        ys = [sum(float(r[f"ceiling_kept_{k:g}"]) / float(r["human_distance_mean"]) for r in group) / len(group)
              for k in KEPT]
        ax.plot([100 * k for k in KEPT], ys, marker="o", label=f"{name} ({planner})")
    ax.axhline(GOAL, color="grey", linestyle="--", linewidth=1)
    ax.axvline(90, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("throughput kept (% of the length set's)")
    ax.set_ylabel("ceiling of the mean distance to people ÷ the fleet's")
    ax.set_title("What the same deliveries could reach (the goal: 1.3 at 90 %)")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    fleet_study_options(parser, "docs/results/priority_tradeoff/bound")
    args = parser.parse_args(argv)
    planners, seeds_for, out = fleet_study_setup(parser, args)
    started = time.time()
    rows = []
    for name in (x for x in args.layouts.split(",") if x):
        for planner in planners:
            for seed in range(seeds_for.get(name, args.seeds)):
                row = run_one(name, planner, seed, args.ticks)
                rows.append(row)
                print(f"{name:20} {planner:6} seed {seed}: fleet {row['human_distance_mean']}, ceiling at 90 % "
                      f"{row.get('ceiling_kept_0.9')}, throughput kept at +30 % {row.get('kept_at_goal')} "
                      f"({row['trips']} trips)", flush=True)
    plot([r for r in rows if "kept_at_goal" in r], out / "bound.png")
    command = (f"python -m experiments.human_distance_bound --out {args.out} --layouts {args.layouts} --planners "
               f"{args.planners} --seeds {args.seeds} --seeds-for {args.seeds_for} --ticks {args.ticks}")
    write_study(out, "bound", COLUMNS, rows, command, started, cap=CAP, tail=TAIL, kept=list(KEPT))
    print(f"wrote {out / 'bound.csv'} ({len(rows)} rows) and {out / 'bound.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
