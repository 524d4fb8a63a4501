"""The project's side of the POGEMA bridge: a planner in this process drives POGEMA's env in another.

`PogemaEnv` starts `warehouse.pogema.child` with the POGEMA environment's
python (`warehouse.pogema.venv`) and talks to it in JSON lines over its
stdin/stdout: ``reset`` gives positions, targets and the grid, ``step``
(POGEMA actions) gives positions, targets, whether the episode is over and
POGEMA's metrics. `run_instance` plays one published instance with a
planner behind the planner protocol (``step(positions, goals) -> next
cells``, (row, col) cells) and checks itself after every step:

* **refused moves**: the planner's intended cells are compared with the
  cells POGEMA moved the agents to; a robot-step where they differ is a
  refused move (POGEMA's ``soft`` collision rule refused it). A planner
  with no vertex or swap conflict has none; the count goes in the results.
* **the metric**: POGEMA's ``avg_throughput`` must equal this side's recount
  (targets reached by all agents ÷ the episode's steps), else `BridgeError`.
* **the targets**: every new target POGEMA issues must be the next one of
  the agent's target sequence (`PogemaEnv.future_targets`), the sequence
  the no-interaction ceiling is computed from, else `BridgeError`.

Coordinates are POGEMA's ``ignore_borders=True`` ones, (row, column) of the
map text, the same as the planner protocol's; actions are POGEMA's 0 idle,
1 up, 2 down, 3 left, 4 right (`ACTIONS`). As published with POGEMA 1.3.x, a
new target may be the agent's own cell; it counts as reached when the agent
is still there after the next step.
"""

from __future__ import annotations

import contextlib
import json
import math
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from warehouse.layout import Layout
from warehouse.pogema.venv import POGEMA_VERSION

Cell = tuple[int, int]
CHILD = Path(__file__).with_name("child.py")
DATA = Path(__file__).with_name("data")
ACTIONS: dict[Cell, int] = {(0, 0): 0, (-1, 0): 1, (1, 0): 2, (0, -1): 3, (0, 1): 4}
"""POGEMA's action for each (row, column) step: 0 idle, 1 up, 2 down, 3 left, 4 right."""
SUITES: dict[str, dict[str, Any]] = {
    "warehouse": {"folder": "03-warehouse", "map_name": "wfi_warehouse", "seed": None},
    "random": {"folder": "01-random", "map_name": None, "seed": 0},
}
"""Per suite: its data folder, and what its config.yaml fixes (the one map, or the one seed); None: varies."""


class BridgeError(RuntimeError):
    """The bridge or a check failed; the message names the instance and what went wrong."""


def suite_dir(suite: str) -> Path:
    if suite not in SUITES:
        raise ValueError(f"suite: expected one of {', '.join(SUITES)}, got {suite!r}")
    return DATA / str(SUITES[suite]["folder"])


def action_for(cell: Sequence[int], nxt: Sequence[int], robot: int = 0) -> int:
    """POGEMA's action that takes an agent from `cell` to `nxt` (a 4-neighbour or the cell itself)."""
    step = (int(nxt[0]) - int(cell[0]), int(nxt[1]) - int(cell[1]))
    if step not in ACTIONS:
        raise BridgeError(f"robot {robot}: the planner moved it from {tuple(cell)} to {tuple(nxt)}, "
                          "which is neither a 4-neighbour nor its own cell")
    return ACTIONS[step]


def cell_after(cell: Sequence[int], action: int) -> Cell:
    """Where POGEMA's `action` would take an agent on `cell` (ignoring obstacles and other agents)."""
    for (dr, dc), a in ACTIONS.items():
        if a == action:
            return int(cell[0]) + dr, int(cell[1]) + dc
    raise ValueError(f"action: expected 0-4, got {action!r}")


# ---------------------------------------------------------------- the pipe
@dataclass(frozen=True)
class Reset:
    positions: list[Cell]
    targets: list[Cell]
    grid: list[str]
    """Rows of the map, ``#`` obstacle, ``.`` free."""
    max_episode_steps: int
    pogema_version: str

    @property
    def free(self) -> np.ndarray:
        """The map as the planner protocol takes it: a boolean H × W array, True = traversable."""
        return np.array([[ch == "." for ch in row] for row in self.grid], dtype=bool)


@dataclass(frozen=True)
class Step:
    positions: list[Cell]
    targets: list[Cell]
    done: bool
    metrics: dict[str, float]


def _cells(value: Any, what: str) -> list[Cell]:
    try:
        return [(int(r), int(c)) for r, c in value]
    except (TypeError, ValueError):
        raise BridgeError(f"POGEMA child: {what}: expected a list of [row, col], got {value!r:.200}") from None


class PogemaEnv:
    """One POGEMA lifelong environment in a child process; use as a context manager.

    `python` is the POGEMA environment's interpreter, `script` the child
    (`warehouse.pogema.child`; another script speaking the same protocol
    will do, as in the tests).
    """

    def __init__(self, python: str | Path, script: str | Path = CHILD) -> None:
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 (closed in close())
        try:
            self._proc = subprocess.Popen([str(python), "-u", str(script)], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=self._stderr, text=True, bufsize=1)
        except OSError as exc:
            self._stderr.close()
            raise BridgeError(f"cannot start the POGEMA child with {python}: {exc.strerror}") from None

    def __enter__(self) -> PogemaEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def request(self, msg: dict[str, Any]) -> dict[str, Any]:
        """Send one command, return its reply; `BridgeError` on an error reply or a dead child."""
        proc = self._proc
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(msg) + "\n")
            proc.stdin.flush()
            line = proc.stdout.readline()
        except (BrokenPipeError, OSError):
            line = ""
        if not line:
            raise BridgeError(f"the POGEMA child exited during {msg.get('cmd')!r}: {self._child_error()}")
        try:
            reply: dict[str, Any] = json.loads(line)
        except ValueError:
            raise BridgeError(f"the POGEMA child wrote a line that is not JSON: {line[:200]!r}") from None
        if "error" in reply:
            raise BridgeError(f"POGEMA child, {msg.get('cmd')!r}: {reply['error']}")
        return reply

    def _child_error(self) -> str:
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(timeout=5)
        self._stderr.seek(0)
        lines = [ln for ln in self._stderr.read().splitlines() if ln.strip()]
        return " | ".join(lines[-5:]) or f"exit code {self._proc.returncode}"

    def reset(self, suite: str, map_name: str, seed: int, num_agents: int,
              max_episode_steps: int | None = None) -> Reset:
        folder = suite_dir(suite)
        r = self.request({"cmd": "reset", "config": str(folder / "config.yaml"), "maps": str(folder / "maps.yaml"),
                          "map_name": map_name, "seed": seed, "num_agents": num_agents,
                          "max_episode_steps": max_episode_steps})
        return Reset(_cells(r["positions"], "positions"), _cells(r["targets"], "targets"), list(r["grid"]),
                     int(r["max_episode_steps"]), str(r["pogema_version"]))

    def step(self, actions: Sequence[int]) -> Step:
        r = self.request({"cmd": "step", "actions": [int(a) for a in actions]})
        return Step(_cells(r["positions"], "positions"), _cells(r["targets"], "targets"), bool(r["done"]),
                    {str(k): float(v) for k, v in r["metrics"].items()})

    def future_targets(self, count: int) -> list[list[Cell]]:
        """Per agent, its current target and the next `count` it gets if it reaches each (POGEMA's own draw)."""
        r = self.request({"cmd": "targets", "count": count})
        return [_cells(seq, "targets") for seq in r["targets"]]

    def close(self) -> None:
        proc = self._proc
        if proc.poll() is None:
            try:
                self.request({"cmd": "close"})
                proc.wait(timeout=10)
            except (BridgeError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()
        self._stderr.close()


# ---------------------------------------------------------------- planners (local adapter)
class Planner(Protocol):
    """The planner protocol: one (row, col) per robot in, next cells (moves or stays, no conflicts) out."""

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell]) -> list[Cell]: ...


def layout_from_free(free: np.ndarray, name: str = "pogema") -> Layout:
    """A `Layout` with the obstacles of `free` (True = traversable) as shelves, for today's planners."""
    grid = np.asarray(free, dtype=bool)
    if grid.ndim != 2 or not grid.size:
        raise ValueError(f"free: need a non-empty 2-D boolean array, got shape {grid.shape}")
    h, w = grid.shape
    text = "\n".join("".join("." if v else "#" for v in row) for row in grid.tolist())
    shelves = frozenset((r, c) for r in range(h) for c in range(w) if not grid[r, c])
    return Layout(text=text, height=h, width=w, shelves=shelves, desks=(), goals=(), robot_starts=(),
                  human_starts=(), name=name)


class _OnLayout:
    """Conversions between protocol cells and flat cells of the planners' `Layout`."""

    def __init__(self, free: np.ndarray) -> None:
        self.layout = layout_from_free(free)
        self.n_robots = -1

    def flat(self, cells: Sequence[Cell], what: str) -> list[int]:
        lay = self.layout
        out = []
        for i, (r, c) in enumerate(cells):
            if not (0 <= r < lay.height and 0 <= c < lay.width) or (r, c) in lay.shelves:
                raise ValueError(f"{what}[{i}]: {(r, c)} is not a free cell of the {lay.height} x {lay.width} map")
            out.append(r * lay.width + c)
        return out

    def inputs(self, positions: Sequence[Cell], goals: Sequence[Cell]) -> tuple[list[int], list[int]]:
        if len(positions) != len(goals):
            raise ValueError(f"goals: need one per robot ({len(positions)}), got {len(goals)}")
        if self.n_robots >= 0 and len(positions) != self.n_robots:
            raise ValueError(f"positions: this planner runs {self.n_robots} robots, got {len(positions)}")
        self.n_robots = len(positions)
        return self.flat(positions, "positions"), self.flat(goals, "goals")

    def cells(self, flat: Sequence[int]) -> list[Cell]:
        return [divmod(int(c), self.layout.width) for c in flat]


class PlainPibt(_OnLayout):
    """``pibt``: `warehouse.pibt.pibt_step` with shortest-distance preferences (ties by action order) and
    PIBT's priorities (ticks since the robot's last goal, ties by robot index), as `pibt.run_lifelong`."""

    def __init__(self, free: np.ndarray, seed: int = 0) -> None:
        from warehouse.pibt import PibtGrid, Priorities

        super().__init__(free)
        self.grid = PibtGrid(self.layout)
        self.priorities: Priorities | None = None

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell]) -> list[Cell]:
        from warehouse.pibt import Priorities, distance_preferences, pibt_step

        pos, goal = self.inputs(positions, goals)
        if self.priorities is None:
            self.priorities = Priorities(len(pos))
        prefs = distance_preferences(self.grid, pos, goal)
        nxt = pibt_step(self.grid, pos, prefs, self.priorities.values())
        self.priorities.update([a == g for a, g in zip(nxt, goal, strict=True)])
        return self.cells(nxt)


class FleetPibt(_OnLayout):
    """``pibt-fleet``: PIBT as the served fleet runs its ``pibt`` planner (`warehouse.fleet.FleetSim`):
    shortest-distance preferences with ties at random, priorities the ticks since the robot's leg started
    (ties by robot index), and a robot that has not come closer to its goal for 18 ticks (3 × the fleet's
    ``fallback_after``) ranks staying last. A leg ends when the robot reaches its goal."""

    LONG_STALL = 18

    def __init__(self, free: np.ndarray, seed: int = 0) -> None:
        from warehouse.pibt import PibtGrid

        super().__init__(free)
        self.grid = PibtGrid(self.layout)
        self.rng = np.random.default_rng(seed)
        self.prev_goal: list[int] = []
        self.leg_ticks: list[int] = []
        self.best: list[int] = []
        self.stall: list[int] = []

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell]) -> list[Cell]:
        from warehouse.pibt import distance_preferences, pibt_step

        pos, goal = self.inputs(positions, goals)
        n = len(pos)
        if not self.prev_goal:
            self.prev_goal, self.leg_ticks, self.best, self.stall = [-1] * n, [0] * n, [-1] * n, [0] * n
        priorities = []
        for i in range(n):
            if goal[i] != self.prev_goal[i] or pos[i] == self.prev_goal[i]:  # reached: a new leg
                self.leg_ticks[i], self.best[i], self.stall[i] = 0, -1, 0
            self.prev_goal[i] = goal[i]
            left = self.grid.distances(goal[i])[pos[i]]
            if self.best[i] < 0 or left < self.best[i]:
                self.best[i], self.stall[i] = left, 0
            else:
                self.stall[i] += 1
            self.leg_ticks[i] += 1
            priorities.append(self.leg_ticks[i] + (n - i) / (n + 1))
        prefs = distance_preferences(self.grid, pos, goal, self.rng)
        for i in range(n):
            if self.stall[i] >= self.LONG_STALL:
                prefs[i] = [c for c in prefs[i] if c != pos[i]] + [pos[i]]
        return self.cells(pibt_step(self.grid, pos, prefs, priorities))


class Baseline(_OnLayout):
    """``baseline``: prioritised space-time A* as the served fleet runs it (`warehouse.planning.
    BaselineController`: windowed, 24 ticks, replanned every tick, then its conflict pass)."""

    def __init__(self, free: np.ndarray, seed: int = 0) -> None:
        from warehouse.planning import BaselineController

        super().__init__(free)
        self.controller = BaselineController(self.layout)

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell]) -> list[Cell]:
        from warehouse.planning import resolve_moves

        pos, goal = self.inputs(positions, goals)
        ctl = self.controller
        routes = ctl.plans(pos, goal, [])
        nxt = [r[1] if len(r) > 1 else c for r, c in zip(routes, pos, strict=True)]
        return self.cells(resolve_moves(pos, nxt, [], ctl.grid.nbrs, ctl.grid.blocked))


PLANNERS: dict[str, Callable[[np.ndarray, int], Planner]] = {"baseline": Baseline, "pibt": PlainPibt, "pibt-fleet": FleetPibt}
"""The bridge's own adapters (today's planners as `pibt.run_lifelong` and the served fleet ran them); every
other name is a planner of the registry (`warehouse.planners.PLANNERS`), built with `make_planner`."""


def planner_names() -> list[str]:
    """Every name `--planner` takes: the bridge's adapters, then the registry's planners (those that need a
    policy read it per map, `warehouse.pogema.learned`)."""
    from warehouse.planners import PLANNERS as REGISTRY

    return [*PLANNERS, *(n for n in REGISTRY if n not in PLANNERS)]


def needs_policy(spec: str) -> bool:
    """Whether planner `spec` (``NAME`` or ``NAME:KEY=VALUE...``) runs on a trained policy."""
    from warehouse.planners import PLANNERS as REGISTRY

    name = spec.split(":")[0]
    return name not in PLANNERS and name in REGISTRY and REGISTRY[name].needs_policy


def default_planner() -> str:
    """The planner used when none is named: `warehouse.planners.DEFAULT`."""
    from warehouse.planners import DEFAULT

    return DEFAULT


def parse_planner(spec: str) -> tuple[str, dict[str, Any]]:
    """``NAME`` or ``NAME:KEY=VALUE:KEY=VALUE`` (a registry planner with options) as (name, options).

    Values are Python literals (``0.5``, ``None``, ``True``) or else strings; ValueError names what is wrong."""
    import ast

    name, *parts = spec.split(":")
    if name not in planner_names():
        raise ValueError(f"planner: expected one of {', '.join(planner_names())}, got {name!r}")
    if parts and name in PLANNERS:
        raise ValueError(f"planner {name!r}: the bridge's own adapter takes no options, got {spec!r}")
    options: dict[str, Any] = {}
    for part in parts:
        key, eq, text = part.partition("=")
        if not eq or not key:
            raise ValueError(f"planner {spec!r}: expected KEY=VALUE after ':', got {part!r}")
        try:
            options[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            options[key] = text
    if "policy" in options:
        raise ValueError(f"planner {spec!r}: the policy comes from --policy-dir (one per map), not an option")
    if options and needs_policy(name):
        from warehouse.planners import PLANNERS as REGISTRY

        known = REGISTRY[name].options()
        for key in options:
            if key not in known:
                raise ValueError(f"{key}: not an option of planner {name!r}; its options are {', '.join(known)}")
    elif options:
        from warehouse.planners.registry import planner_config

        planner_config(name, **options)  # unknown or bad options fail here, before any instance runs
    return name, options


def _make_planner(spec: str, free: np.ndarray, seed: int = 0, policy: str | None = None) -> Planner:
    """Planner `spec` (`parse_planner`) behind the planner protocol: a bridge adapter, or
    `warehouse.planners.make_planner` with the spec's options (and, for a planner that needs one, the policy
    file `policy`, trained on this map)."""
    name, options = parse_planner(spec)
    if name in PLANNERS:
        return PLANNERS[name](free, seed)
    from warehouse.planners import make_planner

    if needs_policy(name):
        if policy is None:
            raise BridgeError(f"planner {name!r} needs a policy trained on the map (--policy-dir)")
        from warehouse.policy import load_policy

        options["policy"] = load_policy(policy)
    return make_planner(name, np.asarray(free, dtype=bool), seed=seed, **options)


# ---------------------------------------------------------------- one instance
def free_path_distances(free: np.ndarray, target: Cell) -> np.ndarray:
    """Shortest 4-connected path lengths over `free` from every cell to `target` (-1: unreachable)."""
    lay = layout_from_free(free)
    return lay.distances_to(target[0] * lay.width + target[1]).reshape(lay.height, lay.width)


def no_interaction_ceiling(free: np.ndarray, starts: Sequence[Cell], targets: Sequence[Sequence[Cell]],
                           steps: int) -> float:
    """The throughput if no agent ever waited for another: POGEMA's metric for agents that cannot meet.

    Each agent walks alone from its start along shortest free paths through
    its target sequence (`targets[i]`: its first target, then each next one
    POGEMA would give it, `PogemaEnv.future_targets`); reaching a target `d`
    steps away takes `d` steps, and one step when the new target is the
    agent's own cell (POGEMA counts it after the next step). The ceiling is
    the targets all agents reach within `steps`, divided by `steps`, the way
    ``avg_throughput`` divides. Waiting, detours and congestion only lower it.
    """
    lay = layout_from_free(free)
    dist: dict[Cell, np.ndarray] = {}
    total = 0
    for i, (start, seq) in enumerate(zip(starts, targets, strict=True)):
        t, cell = 0, start
        for k, goal in enumerate(seq):
            if goal not in dist:
                dist[goal] = lay.distances_to(goal[0] * lay.width + goal[1])
            d = int(dist[goal][cell[0] * lay.width + cell[1]])
            if d < 0:
                raise BridgeError(f"agent {i}: target {k} {goal} cannot be reached from {cell}")
            t += max(d, 1)
            if t > steps:
                break
            total += 1
            cell = goal
        else:
            if seq and t <= steps:
                raise BridgeError(f"agent {i}: its {len(seq)} known targets run out before step {steps}")
    return total / steps


@dataclass(frozen=True)
class Instance:
    """One published instance and the planner to play it with (a sweep item)."""

    suite: str
    map_name: str
    seed: int
    num_agents: int
    planner: str
    python: str
    """The POGEMA environment's python (`warehouse.pogema.venv.ensure_venv`)."""
    steps: int | None = None
    """Episode length; None: the suite's config.yaml (256, what the published results use)."""
    policy: str | None = None
    """The policy file of a planner that needs one (`warehouse.pogema.learned.ensure_policy`); None: no policy."""


@dataclass(frozen=True)
class InstanceResult:
    """One instance's CSV row (the first nine fields are the published columns)."""

    suite: str
    map_name: str
    seed: int
    num_agents: int
    planner: str
    avg_throughput: float
    """POGEMA's ``LifeLongAverageThroughput``: targets reached by all agents ÷ steps."""
    planner_ms_median: float
    """Median wall time of one `planner.step` call, milliseconds."""
    planner_ms_p95: float
    refused_moves: int
    """Robot-steps where POGEMA's cell differs from the planner's intended one."""
    steps: int
    targets_reached: int
    """This side's recount; ``targets_reached / steps == avg_throughput`` is checked."""
    ceiling_throughput: float
    """`no_interaction_ceiling` of the instance."""
    planner_ms_mean: float
    wall_s: float
    """Wall time of the whole instance (reset, ceiling, episode)."""


def percentile(values: Sequence[float], q: float) -> float:
    """The `q`-th percentile (0-100) by linear interpolation between order statistics, as numpy's default."""
    if not values:
        return math.nan
    return float(np.percentile(np.asarray(values, dtype=float), q))


def run_instance(inst: Instance) -> InstanceResult:
    """Play `inst` through POGEMA with its planner, checking the bridge after every step (module docstring)."""
    wall = time.perf_counter()
    where = f"{inst.suite} {inst.map_name} seed {inst.seed}, {inst.num_agents} agents, {inst.planner}"
    try:
        return _run(inst, wall)
    except BridgeError as exc:
        raise BridgeError(f"{where}: {exc}") from None


def _run(inst: Instance, wall: float) -> InstanceResult:
    with PogemaEnv(inst.python) as env:
        first = env.reset(inst.suite, inst.map_name, inst.seed, inst.num_agents, inst.steps)
        if first.pogema_version != POGEMA_VERSION:
            raise BridgeError(f"the child runs POGEMA {first.pogema_version}, not {POGEMA_VERSION}")
        steps = first.max_episode_steps
        n = len(first.positions)
        if n != inst.num_agents:
            raise BridgeError(f"POGEMA placed {n} agents, not {inst.num_agents}")
        free = first.free
        future = env.future_targets(steps)
        ceiling = no_interaction_ceiling(free, first.positions, future, steps)
        try:
            planner = _make_planner(inst.planner, free, seed=inst.seed, policy=inst.policy)
        except ValueError as exc:  # a policy trained on another map, or a bad file
            raise BridgeError(str(exc)) from None
        positions, targets = first.positions, first.targets
        issued = [0] * n  # index of each agent's current target in `future`
        reached = refused = 0
        times: list[float] = []
        state: Step | None = None
        for t in range(steps):
            t0 = time.perf_counter()
            nxt = planner.step(positions, targets)
            times.append(1000 * (time.perf_counter() - t0))
            if len(nxt) != n:
                raise BridgeError(f"step {t}: the planner returned {len(nxt)} cells for {n} robots")
            actions = [action_for(a, b, i) for i, (a, b) in enumerate(zip(positions, nxt, strict=True))]
            state = env.step(actions)
            refused += sum(1 for a, b in zip(nxt, state.positions, strict=True) if tuple(a) != b)
            for i in range(n):
                if state.positions[i] == targets[i]:
                    reached += 1
                    issued[i] += 1
                    if issued[i] >= len(future[i]) or state.targets[i] != future[i][issued[i]]:
                        raise BridgeError(f"step {t}: agent {i} got target {state.targets[i]}, not the next one "
                                          "of its sequence")
                elif state.targets[i] != targets[i]:
                    raise BridgeError(f"step {t}: agent {i}'s target changed without it being reached")
            positions, targets = state.positions, state.targets
            if state.done != (t == steps - 1):
                raise BridgeError(f"step {t}: POGEMA says done={state.done} with {steps} steps per episode")
        assert state is not None
        if "avg_throughput" not in state.metrics:
            raise BridgeError(f"POGEMA reported no avg_throughput at the end (metrics: {state.metrics})")
        throughput = state.metrics["avg_throughput"]
        if not math.isclose(throughput, reached / steps, rel_tol=0, abs_tol=1e-12):
            raise BridgeError(f"POGEMA's avg_throughput {throughput} is not the recount {reached} / {steps}")
    return InstanceResult(
        suite=inst.suite, map_name=inst.map_name, seed=inst.seed, num_agents=n, planner=inst.planner,
        avg_throughput=throughput, planner_ms_median=statistics.median(times), planner_ms_p95=percentile(times, 95),
        refused_moves=refused, steps=steps, targets_reached=reached, ceiling_throughput=ceiling,
        planner_ms_mean=statistics.fmean(times), wall_s=time.perf_counter() - wall)
