"""The planner registry: names, their options classes, and `make_planner`.

`DEFAULT` is the planner with the most lifelong deliveries per 100 ticks, relative to the best
planner on each layout and averaged over three layouts (two generated warehouses that no reported
figure uses, and the hard layout cross_41), among the planners that need no trained policy (``qtable`` needs a policy trained on the layout, so it is no
candidate): `warehouse.lifelong.run_lifelong`, 1,000 ticks, seeds 0-4, the layouts' own robots and
humans. ``pibt`` 20.38 / 23.96 / 5.20 deliveries per 100 ticks, ``baseline`` 20.82 / 24.30 / 4.80
on two generated warehouses and cross_41: the baseline is ahead by under 2 % on the open
generated floors and behind by 8 % on cross_41, where one seed fell to 2.10 (robots blocked in its
pockets); relative to each layout's best, ``pibt`` averages 0.988 and ``baseline`` 0.974::

    .venv/bin/warehouse layout generate --width 33 --height 29 --desks 4 --goals 6 --robots 12 \\
        --humans 4 --seed 11 --out gen33.txt
    .venv/bin/warehouse layout generate --width 41 --height 25 --desks 5 --goals 8 --robots 16 \\
        --humans 6 --shelf-length 7 --seed 23 --out gen41.txt
    .venv/bin/python -m warehouse.planners --layout gen33.txt --ticks 1000 --seeds 5   # and gen41.txt, cross_41
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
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

    def option_docs(self) -> dict[str, str]:
        """Each option's docstring (the string literal under its field), by name."""
        return field_docs(self.config)


def field_docs(cls: type) -> dict[str, str]:
    """The docstrings under the fields of dataclass `cls`, read from its source."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    out: dict[str, str] = {}
    for node, after in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            out[node.target.id] = " ".join(after.value.value.split())
    return out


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
