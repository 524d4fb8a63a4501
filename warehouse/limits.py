"""Episode step limits and training schedules derived from the map instead of constants.

A stage-4 robot walks from its start cell to its desk, from the desk to one
of the goals and back to the desk. The *longest route* of a layout is the
largest such walk, in shortest-path steps around the shelves, over the
robots and every goal a robot may be sent to:

    longest = max over robots i, goals g of
              lead(i) + dist(desk(i), g) + dist(g, desk(i))

where ``desk(i)`` is desk ``i mod desks`` and ``lead(i)`` is the walk from
robot i's start cell to its desk (fixed starts), or the farthest floor cell
from that desk (random starts: a robot may start anywhere). The default
step limit is

    max_steps = max(floor, ceil(factor * longest))

with ``factor = 3`` (room for waiting and detours around robots and
humans) and ``floor = 200`` (the thesis's limit, so the 21×21 default
layout keeps its 200 steps and short routes on small maps still get time to
learn in).

The default training schedule scales the same way (`schedule_scale`,
`map_schedule`): every stage's thesis episodes times ``max(1, L / 47)``, 47
being the default layout's longest route, rounded up.

With one table shared by a fleet of n robots, stage 4 and the lifelong stage
are shortened by the fleet (`fleet_scale`): stage 4 runs ``8 / n`` of its
map episodes when n > 8, the lifelong stage ``16 / n`` of its 300 when n > 16.
Each of their episodes gives the shared table n robots' experience, and the
map's schedule was made for tables learning from one robot each (or 8 at
most). The literal thesis configuration (`warehouse.qlearning.FAITHFUL`)
keeps the map's schedule.

The default table sharing follows the fleet (`shares_table`): stage 4 trains
one Q-table for all robots when it has more than 8 robots, else one table per
robot (the thesis's). With one table per robot each table learns from 1/n of
stage 4's experience (and n tables take n times the memory: 3.7 GiB for
big_64's 50); the default layout's 3 robots keep their own tables. Every
fleet, sharing or not, trains 300 episodes of the tuned configuration's
lifelong stage after stage 4 (`default_lifelong_episodes`, at the stage's
learning rate 0.02, `QLearningConfig.lifelong_alpha`). A wait
costs the configuration's 1 in every fleet (docs/design-notes.md, "a wait costs
1 in every fleet").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse.layout import Layout, LayoutError

DEFAULT_FACTOR = 3.0
"""Multiple of the longest route (see the module docstring)."""
DEFAULT_FLOOR = 200
"""The least step limit (the thesis's constant)."""

Starts = Literal["fixed", "random"]


@dataclass(frozen=True)
class RouteBound:
    """The longest stage-4 route of a layout and the robot/goal it belongs to."""

    steps: int
    """Shortest-path steps of the longest start → desk → goal → desk walk."""
    robot: int
    """The robot whose walk it is."""
    goal: int
    """Index of the goal (in `Layout.goals`) on that walk."""
    lead: int
    """Steps of the first leg (start cell → desk) within `steps`."""


def longest_route(layout: Layout, robots: int | None = None, starts: Starts = "fixed") -> RouteBound:
    """The longest start → desk → goal → desk shortest route of `layout` (module docstring).

    `robots` defaults to the layout's robot start cells (at least one robot,
    for layouts without start cells). With fixed starts, robots beyond the
    layout's start cells are not allowed (they have no start cell).
    """
    n_desks = len(layout.desks)
    n = robots if robots is not None else max(1, len(layout.robot_starts))
    if n < 1:
        raise LayoutError(f"robots: must be at least 1, got {n}")
    if starts == "fixed" and n > len(layout.robot_starts):
        raise LayoutError(
            f"robots: {n} robots but the layout has only {len(layout.robot_starts)} robot start cells ('R') "
            "(use random starts to place more)"
        )
    if starts not in ("fixed", "random"):
        raise ValueError(f"starts: expected 'fixed' or 'random', got {starts!r}")
    desk_dist = [layout.distances_to(layout.index(d)) for d in layout.desks]
    goal_cells = [layout.index(g) for g in layout.goals]
    best: RouteBound | None = None
    for i in range(n):
        dist = desk_dist[i % n_desks]
        if starts == "fixed":
            lead = int(dist[layout.index(layout.robot_starts[i])])
        else:
            lead = int(dist.max())  # the farthest reachable floor cell (unreachable cells are -1)
        # Shortest paths are symmetric on the grid: desk → goal equals goal → desk.
        round_trips = [2 * int(dist[g]) for g in goal_cells]
        g = int(np.argmax(round_trips))
        if min(lead, round_trips[g]) < 0:  # parse_layout rules this out; guard hand-built layouts
            raise LayoutError(f"robot {i}: its desk, start cell or goal {g} is unreachable")
        steps = lead + round_trips[g]
        if best is None or steps > best.steps:
            best = RouteBound(steps=steps, robot=i, goal=g, lead=lead)
    assert best is not None
    return best


def default_max_steps(
    layout: Layout,
    robots: int | None = None,
    *,
    starts: Starts = "fixed",
    factor: float = DEFAULT_FACTOR,
    floor: int = DEFAULT_FLOOR,
) -> int:
    """The step limit of `layout`: ``max(floor, ceil(factor * longest route))`` (module docstring)."""
    if factor <= 0:
        raise ValueError(f"factor: must be positive, got {factor}")
    if floor < 1:
        raise ValueError(f"floor: must be at least 1, got {floor}")
    return max(floor, math.ceil(factor * longest_route(layout, robots, starts).steps))


def max_steps_rule(factor: float = DEFAULT_FACTOR, floor: int = DEFAULT_FLOOR) -> str:
    """The rule `default_max_steps` applies, as recorded in a policy's ``max_steps_source``."""
    return f"map: max({floor}, ceil({factor:g} x L))"


def resolve_max_steps(
    layout: Layout, robots: int | None, max_steps: int | None, *, starts: Starts = "fixed"
) -> tuple[int, str]:
    """(step limit, where it came from): `max_steps` as given (``"--max-steps"``), else the map's
    `default_max_steps` with its rule (`max_steps_rule`) and the longest route L."""
    if max_steps is not None:
        if max_steps < 1:
            raise ValueError(f"max_steps: must be at least 1, got {max_steps}")
        return int(max_steps), "--max-steps"
    value = default_max_steps(layout, robots, starts=starts)
    return value, max_steps_rule()


def route_robots(layout: Layout, robots: int | None) -> int | None:
    """The robots whose routes bound a training run's step limit: `robots` capped at the layout's
    start cells (fixed starts have no start cell for more); None: every start cell."""
    if robots is None:
        return None
    return max(1, min(robots, len(layout.robot_starts)))


# ----------------------------------------------------------------------- schedules
REFERENCE_ROUTE = 47
"""The longest route of the default 21×21 layout (thesis Table 11), the yardstick of `schedule_scale`."""


def schedule_scale(layout: Layout, robots: int | None = None) -> float:
    """How much longer the default schedule is on `layout`: ``max(1, L / REFERENCE_ROUTE)``.

    L is the layout's longest start → desk → goal → desk shortest route (`longest_route`, fixed
    starts, the robots `route_robots` names). On the default layout L = 47, so the factor is 1
    and the thesis schedule is kept exactly; a map whose routes are five times as long gets five
    times the episodes per stage (zero tables learn from rewards that must travel back along the
    route one update at a time, so longer routes need more episodes; chosen on big_64 and
    cross_41, see docs/hard_layouts.md).
    """
    return max(1.0, longest_route(layout, route_robots(layout, robots)).steps / REFERENCE_ROUTE)


def schedule_rule() -> str:
    """The rule `map_schedule` applies, as recorded in a policy's ``schedule_source``."""
    return f"map: thesis schedule x max(1, L / {REFERENCE_ROUTE})"


def map_schedule(schedule: tuple[int, ...], layout: Layout, robots: int | None = None) -> tuple[tuple[int, ...], float]:
    """The default schedule on `layout`: every stage's episodes times `schedule_scale`, rounded up.

    Returns (schedule, factor); with factor 1 the schedule comes back unchanged.
    """
    factor = schedule_scale(layout, robots)
    if factor == 1.0:
        return tuple(schedule), 1.0
    return tuple(math.ceil(e * factor) for e in schedule), factor


# ----------------------------------------------------------------------- table sharing
SHARED_TABLE_ROBOTS = 8
"""Stage 4 shares one Q-table by default when it trains more robots than this (`shares_table`)."""


def stage4_robots(layout: Layout, robots: int | None = None) -> int:
    """The robots of a training run's stage 4: `robots`, else the layout's start cells (at least 1)."""
    return robots if robots is not None else max(1, len(layout.robot_starts))


def shares_table(layout: Layout, robots: int | None = None) -> bool:
    """Whether stage 4 trains one shared Q-table by default: more than `SHARED_TABLE_ROBOTS` robots.

    One table per robot gives each table 1/n of stage 4's experience and costs n tables of
    memory; on big_64 (50 robots, seed 0) sharing lifts greedy success from 0.74 / 0.60 to
    0.79 / 0.67 (fixed / random starts) with 79 s of training instead of 121-439 s and 75 MiB of
    tables instead of 3.7 GiB (docs/hard_layouts.md). Up to 8 robots (every other shipped
    layout, the default's 3) the thesis's one table per robot stays.
    """
    return stage4_robots(layout, robots) > SHARED_TABLE_ROBOTS


def sharing_rule() -> str:
    """The rule `shares_table` applies, as recorded in a policy's ``shared_table_source``."""
    return f"map: one table when stage 4 trains more than {SHARED_TABLE_ROBOTS} robots"


# ----------------------------------------------------------------------- the lifelong stage
LIFELONG_EPISODES = 300
"""Episodes of the tuned configuration's lifelong stage (`default_lifelong_episodes`)."""


LIFELONG_FLEET = 16
"""A shared table's lifelong stage runs ``LIFELONG_FLEET / n`` of its episodes for n robots above this
(`default_lifelong_episodes`): on fishbone_48 (16 robots) half the stage lost greedy success."""


def default_lifelong_episodes(layout: Layout, robots: int | None = None, shared: bool = False) -> int:
    """Episodes of the tuned configuration's lifelong stage on `layout` with `robots`: 300, times
    `fleet_scale` with `LIFELONG_FLEET` (16 / n above 16 robots, rounded up) when stage 4 trains one
    table for all robots (`shared`).

    Each episode lasts the step limit's ticks (``max(200, ceil(3 x L))``) with every robot busy, so
    the stage's experience already grows with the map; it learns at its own rate
    (`QLearningConfig.lifelong_alpha`, 0.02 in tuned), for every fleet; both were chosen on the tuning
    layouts (docs/design-notes.md, the lifelong stage). A shared table learns from every robot of
    each episode, so a fleet of n > 16 robots runs ``300 x 16 / n`` episodes (`fleet_scale`).
    """
    return math.ceil(LIFELONG_EPISODES * fleet_scale(layout, robots, shared, LIFELONG_FLEET))


def lifelong_rule(scale: float = 1.0) -> str:
    """The rule `default_lifelong_episodes` applies, as recorded in a policy's ``lifelong_stage_source``
    (`scale`: its `fleet_scale`)."""
    if scale == 1.0:
        return f"default: {LIFELONG_EPISODES} episodes for every fleet"
    return f"default: {LIFELONG_EPISODES} episodes x {fleet_rule_text(LIFELONG_FLEET)}"


# ----------------------------------------------------------------------- the fleet
def fleet_scale(layout: Layout, robots: int | None = None, shared: bool = True,
                fleet: int = SHARED_TABLE_ROBOTS) -> float:
    """The share of its map schedule that a stage of a shared table runs: ``fleet / n`` when stage 4
    trains one table (`shared`) for n > `fleet` robots, else 1. Stage 4 takes `fleet` =
    `SHARED_TABLE_ROBOTS` (8), the lifelong stage `LIFELONG_FLEET` (16).

    An episode of a shared table gives it the experience of every robot on the floor, while the map's
    schedule (`map_schedule`) was made for tables that learn from one robot each (the thesis's 3),
    or from up to 8; so a larger fleet needs proportionally fewer episodes for the same experience.
    Chosen on blocks_56, fishbone_48 and tune_comb_25 (greedy success of the map's schedule and of
    the shortened one, seed 0); big_64 and the MovingAI map were not used.
    """
    n = stage4_robots(layout, robots)
    if not shared or n <= fleet:
        return 1.0
    return fleet / n


def fleet_rule_text(fleet: int = SHARED_TABLE_ROBOTS) -> str:
    """`fleet_scale` as the sources of a policy's schedule and lifelong stage name it."""
    return f"{fleet} / robots (one shared table)"
