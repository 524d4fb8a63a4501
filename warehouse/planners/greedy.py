"""``qtable-greedy``: each robot takes its greedy Q-move; stalled robots take shortest-path fallback steps.

Kept for comparison (the scalability study's ``tl-cl-greedy``), not served.
The moves are chosen independently, so two robots may choose the same cell:
in the served fleet the world's move rule (`warehouse.core.move_fleet`)
refuses such moves, and `step` turns them into waits the same way round
(`warehouse.planning.resolve_moves`: lower robot index first), so its answer
keeps the protocol's promise of no vertex or swap conflict.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse.layout import Layout
from warehouse.pibt import STAY
from warehouse.planners.base import (
    CellPlanner,
    RobotProgress,
    StepReport,
    Tracker,
)
from warehouse.planners.pibt import _check_ticks
from warehouse.planners.qrows import QRows
from warehouse.planning import resolve_moves
from warehouse.policy import Policy
from warehouse.qlearning import greedy
from warehouse.sim import N_ACTIONS


@dataclass(frozen=True)
class GreedyConfig:
    """Options of the ``qtable-greedy`` planner."""

    policy: Policy | None = None
    """The trained policy whose greedy moves the robots take (required)."""
    fallback_after: int = 6
    """A busy robot that has not come closer for this many ticks takes shortest-path steps instead."""

    def __post_init__(self) -> None:
        if not isinstance(self.policy, Policy):
            raise ValueError("policy: the qtable planners need a trained policy (policy=Policy), got "
                             f"{type(self.policy).__name__}")
        _check_ticks("fallback_after", self.fallback_after, 0)


class GreedyPlanner(CellPlanner):
    """Greedy Q-moves per robot; idle robots in a busy robot's way step aside (module docstring)."""

    name = "qtable-greedy"

    def __init__(self, layout: Layout, config: GreedyConfig, rng: np.random.Generator) -> None:
        assert config.policy is not None  # GreedyConfig refuses None
        self.q = QRows(config.policy)
        self.layout = layout
        self.config = config
        self.rng = rng
        self.tracker = Tracker(self.layout)
        self.last = StepReport()
        self._dist: dict[int, list[int]] = {}

    def step_cells(
        self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
        progress: Sequence[RobotProgress] | None = None,
    ) -> list[int]:
        tracked = progress is None
        robots: Sequence[RobotProgress] = self.tracker.update(positions, goals) if progress is None else progress
        actions = self._choose(list(positions), list(goals), list(blocked), robots)
        nbrs = self.layout.neighbours
        wanted = [c if a < 0 else nbrs[c][a] for c, a in zip(positions, actions, strict=True)]
        nxt = resolve_moves(positions, wanted, blocked, nbrs, self.q.shelf)
        self.last.next_cells = nxt  # a chosen move the conflict pass turned into a wait: its route is its own cell
        if tracked:
            kept = StepReport(actions=[-1 if c == p else nbrs[p].index(c) for p, c in zip(positions, nxt, strict=True)],
                              cleared=self.last.cleared)
            self.tracker.moved(positions, goals, kept, reset_on_wait=False)
        return nxt

    def _distances(self, goal: int) -> list[int]:
        d = self._dist.get(goal)
        if d is None:
            d = self._dist[goal] = self.layout.distances_to(goal).tolist()
        return d

    def _choose(self, positions: list[int], goals: list[int], humans: list[int],
                robots: Sequence[RobotProgress]) -> list[int]:
        q, nbrs = self.q, self.layout.neighbours
        n = len(positions)
        occ, robot_at = q.occupancy(self.layout.n_cells, positions, humans)
        human_cells = set(humans)
        report = StepReport(actions=[-1] * n)
        intent = report.actions
        wanted: set[int] = set()
        for i in range(n):
            if goals[i] == positions[i]:
                continue
            wanted.add(goals[i])
            if robots[i].stall >= self.config.fallback_after or goals[i] not in q.dest_of:
                action = self._fallback_action(i, positions[i], goals[i], robots[i].stall, human_cells, robot_at)
                if action < 0:
                    continue  # held back by a human or a higher-priority robot
                report.fallback.add(i)
            else:
                s, mask = q.observe(i, positions[i], q.dest_of[goals[i]], robots[i].last_action, occ, robot_at)
                action = greedy(q.table(i)[s].tolist(), mask, self.rng)
                if action == STAY:  # the policy's wait
                    report.cleared.add(i)
                    continue
            intent[i] = action
            target = nbrs[positions[i]][action]
            if target >= 0:
                wanted.add(target)
        # Idle robots parked where a busy robot needs to go step aside.
        for i in range(n):
            cell = positions[i]
            if goals[i] == cell and cell in wanted:
                free = [a for a in range(N_ACTIONS) if self._open(nbrs[cell][a], human_cells, robot_at) and nbrs[cell][a] not in wanted]
                if not free:
                    free = [a for a in range(N_ACTIONS) if self._open(nbrs[cell][a], human_cells, robot_at)]
                if free:
                    intent[i] = free[int(self.rng.integers(len(free)))]
        self.last = report
        return intent

    def _open(self, cell: int, human_cells: set[int], robot_at: list[int]) -> bool:
        return cell >= 0 and not self.q.shelf[cell] and cell not in human_cells and robot_at[cell] < 0

    def _fallback_action(self, robot: int, cell: int, goal: int, stall: int, human_cells: set[int],
                         robot_at: list[int]) -> int:
        """A shortest-path step for a robot that stopped making progress.

        If every shortest step is held by a human, wait for it to move on. If
        it is held by another robot of higher priority (lower index), step to
        a free neighbour instead, so that two robots blocking each other
        cannot wait forever. Once the stall has lasted three times as long,
        any blocked robot steps aside on every other tick or so (at random):
        a human boxed in between robots in a one-cell aisle can then get out.
        Returns -1 to wait.
        """
        nbrs, shelf = self.layout.neighbours, self.q.shelf
        dist = self._distances(goal)
        here = dist[cell]
        steps = [a for a in range(N_ACTIONS) if (j := nbrs[cell][a]) >= 0 and not shelf[j] and dist[j] == here - 1]
        open_steps = [a for a in steps if self._open(nbrs[cell][a], human_cells, robot_at)]
        if open_steps:
            return open_steps[int(self.rng.integers(len(open_steps)))]
        if not steps:
            return -1
        blockers = [robot_at[nbrs[cell][a]] for a in steps]
        long_stall = stall >= 3 * self.config.fallback_after
        yield_now = any(0 <= b < robot for b in blockers) or (long_stall and self.rng.random() < 0.5)
        if not yield_now:
            return -1  # humans walk on, lower-priority robots make way: wait for them
        side = [a for a in range(N_ACTIONS) if self._open(nbrs[cell][a], human_cells, robot_at)]
        if not side:
            return -1
        return side[int(self.rng.integers(len(side)))]
