"""Curriculum stages and the strategies of thesis Table 12, as data.

A `StageSpec` says which environment stage runs, for how many episodes, and
how its Q-table is made from the previous stage's (`entry`):

* ``fresh``    a new table (the learner's initialisation);
* ``reuse``    the previous table as it is (CL in Table 12);
* ``transfer`` inter-task mapping, then the 60 %/60 % threshold and
  attenuation rule (TL, thesis 3.4.5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from warehouse.sim import Stage

Entry = Literal["fresh", "reuse", "transfer"]
StrategyName = Literal["tl-cl", "cl-increasing", "cl-decreasing", "cl-homogeneous", "tl", "rl"]
STRATEGY_NAMES: tuple[StrategyName, ...] = ("tl-cl", "tl", "cl-homogeneous", "cl-increasing", "cl-decreasing", "rl")


@dataclass(frozen=True)
class StageSpec:
    """One stage of a curriculum."""

    stage: Stage
    """Environment stage 1–4."""
    episodes: int
    """Training episodes in this stage."""
    entry: Entry
    """How this stage's Q-table comes from the previous stage's."""
    robots: int | None = None
    """Robots (None: the stage's default, see `WarehouseConfig`)."""
    lifelong: bool = False
    """Stage 4 in lifelong mode (`WarehouseConfig.lifelong`): tasks keep coming for the episode's ticks."""


@dataclass(frozen=True)
class Strategy:
    """A named composition of stages (a row of Table 12)."""

    name: str
    stages: tuple[StageSpec, ...]
    thesis_success: float | None = None
    """The thesis's reported success rate (Table 12), for side-by-side reports."""

    @property
    def schedule(self) -> tuple[int, ...]:
        return tuple(s.episodes for s in self.stages)

    @property
    def total_episodes(self) -> int:
        return sum(self.schedule)


THESIS_SCHEDULES: dict[StrategyName, tuple[int, ...]] = {
    "tl-cl": (900, 1400, 1800, 1900),
    "tl": (4000, 2000),
    "cl-homogeneous": (1500, 1500, 1500, 1500),
    "cl-increasing": (900, 1400, 1800, 1900),
    "cl-decreasing": (1900, 1800, 1400, 900),
    "rl": (6000,),
}
THESIS_SUCCESS: dict[StrategyName, float] = {
    "tl-cl": 0.94, "tl": 0.74, "cl-homogeneous": 0.82, "cl-increasing": 0.89, "cl-decreasing": 0.52, "rl": 0.48,
}


def make_strategy(name: str, episodes: tuple[int, ...] | None = None) -> Strategy:
    """The Table 12 strategy `name`, optionally with another episode schedule of the same length."""
    if name not in THESIS_SCHEDULES:
        raise ValueError(f"strategy: unknown strategy {name!r} (expected one of {', '.join(STRATEGY_NAMES)})")
    key: StrategyName = name
    sched = THESIS_SCHEDULES[key] if episodes is None else tuple(episodes)
    if len(sched) != len(THESIS_SCHEDULES[key]):
        raise ValueError(
            f"episodes: strategy {name} has {len(THESIS_SCHEDULES[key])} stages, "
            f"got {len(sched)} episode counts ({','.join(map(str, sched))})"
        )
    if any(e < 1 for e in sched):
        raise ValueError(f"episodes: every stage needs at least one episode, got {','.join(map(str, sched))}")
    if key == "rl":
        stages: tuple[StageSpec, ...] = (StageSpec(4, sched[0], "fresh"),)
    elif key == "tl":
        # One robot among shelves and humans, then transfer to the stage-4 robots.
        stages = (StageSpec(3, sched[0], "fresh"), StageSpec(4, sched[1], "transfer"))
    else:
        entry: Entry = "transfer" if key == "tl-cl" else "reuse"
        stages = (StageSpec(1, sched[0], "fresh"),) + tuple(
            StageSpec(st, n, entry) for st, n in zip((2, 3, 4), sched[1:], strict=True)  # type: ignore[arg-type]
        )
    return Strategy(name=name, stages=stages, thesis_success=THESIS_SUCCESS[key])
