"""Why greedy robots run out of time: the truncated robots of greedy evaluation, classified.

    .venv/bin/python -m experiments.truncations [--layouts pockets_21,aisles_31,cross_41]
        [--seeds 5] [--episodes-eval 200] [--starts fixed,random] [--loop-break K]
        [--wait-break W] [--give-way G] [--hold-back H] [--window 40] [--policies DIR] [--out out/truncations]

Trains tl-cl with the CLI's defaults per layout and seed as ``experiments/hard_layouts.py`` does
(``--policies DIR`` shares its kept policies), then plays the evaluation of ``warehouse evaluate``
(`warehouse.evaluation.evaluation_world`, the same episodes, seeds and rules) tick by tick and
looks at every robot still on the floor when an episode hits its step limit. Each tick of such a
robot is one of:

* ``move``: it moved;
* ``wait-free``: it waited although a move into a non-contested cell was open (the dynamic
  mask allowed it; the Q-values preferred the wait);
* ``mutual``: it waited because every open move was contested, and the robot contesting its
  *wanted* cell (the open move nearest its destination by shortest path) waited too on that tick;
* ``human``: as above, the wanted cell held a human;
* ``robot``: as above, contested by a robot that moved on that tick.

Over its last ``--window`` ticks the robot is then classified: if it waited on at least half of
them, by its most frequent kind of wait; else ``looping`` when it entered at most half as many
distinct cells as it made moves; else ``too-far`` when its progress (shortest-path steps to its
destination gained, a leg completed counting as the distance it had left) was at least half its
moves (it was on its way but ran out of time), and ``wandering`` otherwise (new cells, no progress). Prints the counts per layout and start mode, and writes ``truncations.csv`` to ``--out``.
"""

from __future__ import annotations

import csv
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness import Session, parser, read_layout
from experiments.hard_layouts import add_greedy_play_options, trained
from warehouse import core
from warehouse.evaluation import (
    GIVE_WAY_TICKS,
    HOLD_BACK_TICKS,
    WAIT_BREAK_TICKS,
    default_loop_break,
    evaluation_rng,
    evaluation_world,
)
from warehouse.policy import Policy
from warehouse.qlearning import _dest_dist, run_episodes
from warehouse.rules import GreedyRules
from warehouse.sim import WarehouseSim, make_grid

TICK_KINDS = ("move", "wait-free", "mutual", "human", "robot")
ROBOT_KINDS = ("wait-free", "mutual", "human", "robot", "looping", "too-far", "wandering")


def classify_robot(kinds: list[str], cells: list[int], progress: int) -> str:
    """The class of a truncated robot from its last ticks' kinds, the cells its moves entered and the
    shortest-path steps it gained towards its destinations over those ticks."""
    waits = [k for k in kinds if k != "move"]
    if waits and 2 * len(waits) >= len(kinds):
        top = Counter(waits).most_common()
        best = top[0][1]
        return next(k for k in TICK_KINDS[1:] if (k, best) in top)
    moves = len(kinds) - len(waits)
    if 2 * len(set(cells)) <= moves:
        return "looping"
    return "too-far" if 2 * progress >= moves else "wandering"


class Tracer:
    """`run_episodes` callbacks that record each live robot's tick kinds and entered cells."""

    def __init__(self, sim_grid: core.Grid, dist: np.ndarray, window: int) -> None:
        self.grid = sim_grid
        self.dist = dist
        self.window = window
        self.before: dict[str, np.ndarray] = {}
        self.kinds: list[list[str]] = []
        self.cells: list[list[int]] = []
        self.gains: list[list[int]] = []
        self.robots: Counter[str] = Counter()
        self.ticks: Counter[str] = Counter()
        self.truncated_robots = 0

    def on_tick(self, sim: WarehouseSim) -> None:
        s = sim.state
        if s.t[0] == 0:
            self.kinds = [[] for _ in range(s.pos.size)]
            self.cells = [[] for _ in range(s.pos.size)]
            self.gains = [[] for _ in range(s.pos.size)]
        self.before = {"pos": s.pos.copy(), "active": s.active.copy(), "occ": s.occ.copy(),
                       "robot_at": s.robot_at.copy(), "human_occ": s.human_occ.copy(), "leg": s.leg.copy(),
                       "legs": s.legs.copy()}

    def on_step(self, sim: WarehouseSim, actions: list[int], rewards: list[float]) -> None:
        b = self.before
        g = self.grid
        for i in range(b["pos"].size):
            if not b["active"][i]:
                continue
            cell = int(b["pos"][i])
            a = actions[i]
            s = sim.state
            dest = int(b["legs"][i, b["leg"][i]])
            if s.leg[i] != b["leg"][i] or not s.active[i]:
                self.gains[i].append(self._far(dest, cell))
            else:
                self.gains[i].append(self._far(dest, cell) - self._far(dest, int(s.pos[i])))
            if a < core.N_MOVES:
                self.kinds[i].append("move")
                self.cells[i].append(int(g.nbrs[cell, a]))
                continue
            bits = int(core.contested_bits_entry(g.nbrs, b["occ"], b["robot_at"], cell, i))
            open_moves = [k for k in range(core.N_MOVES) if g.static_mask[cell, k]]
            if any(not (bits >> k) & 1 for k in open_moves):
                self.kinds[i].append("wait-free")
                continue
            wanted = min(open_moves, key=lambda k: (self._far(dest, int(g.nbrs[cell, k])), k))
            self.kinds[i].append(self._contester(i, int(g.nbrs[cell, wanted]), actions))
        s = sim.state
        if s.t[0] >= g.max_steps and s.active.any():
            for i in np.flatnonzero(s.active).tolist():
                self.truncated_robots += 1
                kinds = self.kinds[i][-self.window:]
                entered = self._entered(i)[-self.window:]
                gain = sum(self.gains[i][-self.window:])
                self.robots[classify_robot(kinds, [c for c in entered if c >= 0], gain)] += 1
                self.ticks.update(kinds)

    def _entered(self, i: int) -> list[int]:
        """The cell each tick of robot i entered (-1 for a wait), aligned with its kinds."""
        it = iter(self.cells[i])
        return [next(it) if k == "move" else -1 for k in self.kinds[i]]

    def _far(self, dest: int, cell: int) -> int:
        d = int(self.dist[dest, cell])
        return d if d >= 0 else self.dist.shape[1] + 1

    def _contester(self, i: int, cell: int, actions: list[int]) -> str:
        b = self.before
        if b["human_occ"][cell]:
            return "human"
        j = int(b["robot_at"][cell])
        if j < 0:  # empty but next to a robot of higher priority
            near = [int(b["robot_at"][c]) for c in self.grid.nbrs[cell, :core.N_MOVES].tolist() if c >= 0]
            higher = [r for r in near if 0 <= r < i]
            j = min(higher) if higher else -1
        if j < 0:
            return "robot"
        return "mutual" if actions[j] >= core.N_MOVES else "robot"


def trace(policy: Policy, episodes: int, seed: int, starts: str, loop_break: int, window: int,
          extra: dict[str, Any]) -> Tracer:
    env, hp, _ = evaluation_world(policy, starts=starts)  # type: ignore[arg-type]
    grid = make_grid(env)
    tracer = Tracer(grid, _dest_dist(grid), window)
    tables = policy.q_tables.copy()
    table_of = [i % len(tables) for i in range(env.n_robots)]
    run_episodes(tables, table_of, env, hp, episodes, evaluation_rng(seed), learn=False,
                 rules=GreedyRules(loop_break=loop_break, **extra), on_tick=tracer.on_tick, on_step=tracer.on_step)
    return tracer


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.truncations")
    ap = parser(__doc__)
    ap.add_argument("--layouts", default="pockets_21,aisles_31,cross_41")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--episodes-eval", type=int, default=200)
    ap.add_argument("--starts", default="fixed,random")
    add_greedy_play_options(ap, wait_break=WAIT_BREAK_TICKS, give_way=GIVE_WAY_TICKS, hold_back=HOLD_BACK_TICKS)
    ap.add_argument("--window", type=int, default=40, help="ticks of a truncated robot's past that classify it")
    ap.add_argument("--policies", default=None, metavar="DIR", help="as experiments/hard_layouts.py --policies")
    ap.add_argument("--out", default="out/truncations")
    args = ap.parse_args(argv)
    if args.window < 1:
        sys.exit("--window: must be at least 1")
    extra: dict[str, Any] = {"wait_break": args.wait_break, "give_way": args.give_way, "hold_back": args.hold_back}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in [n.strip() for n in args.layouts.split(",") if n.strip()]:
        layout = read_layout(name)
        for mode in [m.strip() for m in args.starts.split(",") if m.strip()]:
            robots: Counter[str] = Counter()
            ticks: Counter[str] = Counter()
            truncated = 0
            for seed in range(args.seeds):
                policy, _ = trained(name, layout, seed, None, 1.0, "tuned",
                                    None if args.policies is None else Path(args.policies))
                k = default_loop_break(policy) if args.loop_break is None else args.loop_break
                t = trace(policy, args.episodes_eval, seed, mode, k, args.window, extra)
                robots.update(t.robots)
                ticks.update(t.ticks)
                truncated += t.truncated_robots
            row = {"layout": name, "starts": mode, "seeds": args.seeds, "truncated_robots": truncated}
            row |= {k: robots[k] for k in ROBOT_KINDS}
            row |= {f"ticks_{k}": ticks[k] for k in TICK_KINDS}
            rows.append(row)
            print(f"{name} {mode}: {truncated} truncated robots: "
                  + ", ".join(f"{k} {robots[k]}" for k in ROBOT_KINDS)
                  + " | their last ticks: " + ", ".join(f"{k} {ticks[k]}" for k in TICK_KINDS), flush=True)
    with open(out / "truncations.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    session.write_manifest(out / "truncations.csv")
    print(f"wrote {out}/truncations.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
