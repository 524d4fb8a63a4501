"""The planner registry: names, their options classes, and `make_planner`.

`DEFAULT` was chosen by lifelong throughput on cross_41, a layout no
reported figure uses (8 robots, 8 humans, 1,000 ticks, seeds 0-2)::

    .venv/bin/python -m warehouse.planners.registry --layout cross_41 --ticks 1000 --seeds 3
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from warehouse.layout import Layout
from warehouse.planners.base import Planner, check_free_matches, layout_from_free
from warehouse.planners.baseline import BaselineConfig, BaselinePlanner
from warehouse.planners.greedy import GreedyConfig, GreedyPlanner
from warehouse.planners.pibt import PibtConfig, PibtPlanner, QTableConfig, QTablePlanner


@dataclass(frozen=True)
class PlannerSpec:
    """One registered planner: its options class and how to build it on a layout."""

    name: str
    config: type[Any]
    """The frozen dataclass of its options (every field documented)."""
    build: Callable[[Layout, Any, np.random.Generator], Planner]
    needs_policy: bool
    summary: str

    def options(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self.config)]


PLANNERS: dict[str, PlannerSpec] = {
    spec.name: spec
    for spec in (
        PlannerSpec("qtable", QTableConfig, QTablePlanner, True,
                    "PIBT with each busy robot's moves ordered by its Q-row (the served fleet's default)."),
        PlannerSpec("pibt", PibtConfig, PibtPlanner, False,
                    "Plain PIBT: moves ordered by shortest distance to the goal; no policy needed."),
        PlannerSpec("baseline", BaselineConfig, BaselinePlanner, False,
                    "Prioritised space-time A* over a reservation table, replanned every tick; no policy needed."),
        PlannerSpec("qtable-greedy", GreedyConfig, GreedyPlanner, True,
                    "Each robot's greedy Q-move, conflicts turned into waits (for comparison; not served)."),
    )
}
"""Every planner `make_planner` builds, by name."""

DEFAULT = "pibt"
"""The strongest lifelong planner that needs no policy (see the package docstring for the measurement)."""


def planner_config(name: str, **options: Any) -> Any:
    """The options object of planner `name`, or ValueError naming the unknown planner or option."""
    spec = PLANNERS.get(name)
    if spec is None:
        raise ValueError(f"planner: unknown name {name!r}; expected one of {', '.join(PLANNERS)}")
    known = spec.options()
    for key in options:
        if key not in known:
            raise ValueError(f"{key}: not an option of planner {name!r}; its options are {', '.join(known) or 'none'}")
    return spec.config(**options)


def build_planner(name: str, layout: Layout, rng: np.random.Generator, **options: Any) -> Planner:
    """Planner `name` on `layout`, drawing from `rng` (shared with the world that calls it)."""
    config = planner_config(name, **options)
    return PLANNERS[name].build(layout, config, rng)


def make_planner(name: str, free: np.ndarray, seed: int = 0, *, rng: np.random.Generator | None = None,
                 **options: Any) -> Planner:
    """Planner `name` on the grid `free` (boolean H x W, True = traversable), its randomness seeded by `seed`.

    `options` are the fields of the planner's options class (`PLANNERS[name].config`); the qtable
    planners need ``policy=`` a policy trained on this grid. With `rng` the planner draws from that
    generator instead (a world that shares one stream between planner, tasks and humans).
    """
    config = planner_config(name, **options)
    layout = layout_from_free(free)
    policy = getattr(config, "policy", None)
    if policy is not None:
        check_free_matches(free, policy.layout, "the policy")
        layout = policy.layout
    return PLANNERS[name].build(layout, config, rng if rng is not None else np.random.default_rng(seed))


def _measure(argv: list[str] | None = None) -> int:
    """Lifelong throughput of the planners that need no policy, through the one world loop."""
    from warehouse.layout import resolve_layout
    from warehouse.lifelong import run_lifelong

    ap = argparse.ArgumentParser(description="lifelong deliveries per 100 ticks of the policy-free planners")
    ap.add_argument("--layout", default="cross_41")
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    layout = resolve_layout(args.layout)
    for name, spec in PLANNERS.items():
        if spec.needs_policy:
            continue
        runs = [run_lifelong(layout, None, name, ticks=args.ticks, seed=s).deliveries_per_100 for s in range(args.seeds)]
        print(f"{args.layout} {name}: {sum(runs) / len(runs):.2f} deliveries per 100 ticks "
              f"({', '.join(f'{r:.2f}' for r in runs)})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(_measure())
