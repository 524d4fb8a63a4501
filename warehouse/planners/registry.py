"""The planner registry: names, their options classes, and `make_planner`.

`DEFAULT` is the planner with the most lifelong deliveries per 100 ticks, relative to the best
planner on each layout and averaged over three layouts that no reported figure uses for this choice
(two generated warehouses and the hard layout cross_41), among the planners that need no trained
policy (``qtable`` needs a policy trained on the layout, so it is no candidate); the figures and the
commands that measured them are in docs/design-notes.md ("The default planner").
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
from warehouse.planners.gpibt import GpibtConfig, GpibtPlanner
from warehouse.planners.greedy import GreedyConfig, GreedyPlanner
from warehouse.planners.pibt import PibtConfig, PibtPlanner, QTableConfig, QTablePlanner
from warehouse.planners.qgpibt import QGpibtConfig, QGpibtPlanner
from warehouse.planners.qwppl import QWpplConfig, QWpplPlanner
from warehouse.planners.wppl import WpplConfig, WpplPlanner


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
    """The docstrings under the fields of dataclass `cls` (and of the dataclasses it extends), read from the source."""
    out: dict[str, str] = {}
    for base in reversed(cls.__mro__):  # the most derived class's docstring of a field wins, as its default does
        if not dataclasses.is_dataclass(base):
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(base)))
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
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
        PlannerSpec("gpibt", GpibtConfig, GpibtPlanner, False,
                    "Guided PIBT, compiled: moves ordered by cost-to-go maps that avoid head-on traffic; no policy needed."),
        PlannerSpec("wppl", WpplConfig, WpplPlanner, False,
                    "Windowed guided PIBT with LNS repair by space-time A*, compiled; no policy needed."),
        PlannerSpec("qtable-gpibt", QGpibtConfig, QGpibtPlanner, True,
                    "Guided PIBT with each move's cost-to-go plus the Q-table's learned excess steps (a policy)."),
        PlannerSpec("qtable-wppl", QWpplConfig, QWpplPlanner, True,
                    "Windowed PIBT with LNS repair on cost-to-go maps plus the Q-table's learned excess steps (a policy)."),
        PlannerSpec("qtable-greedy", GreedyConfig, GreedyPlanner, True,
                    "Each robot's greedy Q-move, conflicts turned into waits (for comparison; not served)."),
    )
}
"""Every planner `make_planner` builds, by name."""

DEFAULT = "gpibt"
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
