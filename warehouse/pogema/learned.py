"""Q-tables for POGEMA's maps: a lifelong stage on POGEMA-style targets, trained once per map and cached.

The qtable planners (``qtable``, ``qtable-gpibt``) need a policy trained on
the map they run on, with every cell a robot can be sent to among the
layout's destinations. For a POGEMA map:

* **Targets** (`target_cells`): POGEMA draws a new target uniformly among
  the map's possible target cells: the ``$`` and ``.`` cells of the map text
  when it marks any ``$`` (the warehouse: the 480 cells beside the shelves),
  else every free cell of the agent's connected component (the random maps).
  **Starts** are the ``@`` and ``.`` cells.
* **The layout** (`policy_layout`): the map's obstacles as shelves, the
  target cells of the largest component as destinations (the first written
  ``D``, since a layout needs a desk, the rest ``G``: destinations are desks
  then goals, so every target cell is one). A target in another component
  is no destination; a robot sent there keeps the planner's plain order.
* **Training** (`train_policy`): the project's lifelong stage in POGEMA's
  world. The table starts Bellman-exact on an empty floor
  (`warehouse.qlearning.initial_q_table`, ``shortest-path``: ``V * gamma **
  d``), then episodes of `TrainConfig.steps` ticks run robots on random
  distinct start cells, each with a target drawn uniformly among the
  destinations and a new one as soon as it stands on it, POGEMA's rule. The
  fleet moves by ``qtable-gpibt`` itself on the table being learned (no
  clock: ``budget_ms=None``), and after every tick each busy robot's
  intended move (the cell it ranked first) is updated by eq. 3.23 towards
  ``gamma * max Q(s')`` of the cell PIBT actually left it on (``V``, eq.
  3.24, when that cell is its target); a robot moved elsewhere than it
  intended also updates the move it made. On an empty floor every update
  leaves the table as it is; where robots queue, an intended move that was
  refused, and the cells upstream of a slow stretch, lose value: the
  learned excess that `warehouse.planners.qgpibt` adds to the ranking. No
  value is let above its empty-floor value (the no-interaction bound; an
  update past it is the optimism of the max, not something learned).
* **Cache** (`ensure_policy`): ``DIR/SUITE-MAP.npz``, a policy file
  (`warehouse.policy`) whose metadata holds the training options and time;
  a file trained with other options is refused, never silently reused.

Training draws starts and targets from its own generator (`TrainConfig.seed`),
never from POGEMA's seeds, so no benchmark instance is seen in training.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from warehouse.layout import Layout, parse_layout
from warehouse.policy import Policy, load_policy, make_policy
from warehouse.qlearning import QLearningConfig, initial_q_table

Cell = tuple[int, int]
SUITE_AGENTS: dict[str, tuple[int, ...]] = {"warehouse": (32, 64, 96, 128, 160, 192),
                                            "random": (8, 16, 24, 32, 48, 64)}
"""The agent counts of each suite; training cycles through them, one episode each in turn."""


@dataclass(frozen=True)
class TrainConfig:
    """Options of the lifelong stage on a POGEMA map (chosen on warehouse seeds 10-12, see docs/results/pogema/learned)."""

    episodes: int = 24
    """Episodes of the stage; episode k runs ``agents[k mod len(agents)]`` robots."""
    steps: int = 256
    """Ticks per episode (POGEMA's episode length)."""
    alpha: float = 0.1
    """Learning rate of every update (constant)."""
    gamma: float = 0.95
    """Discount factor; the table's values are ``V * gamma ** steps``."""
    value: float = 100.0
    """V: the value of the move onto the target (the reward K of eqs. 3.20-3.22)."""
    q_weight: float = 1.0
    """The ``qtable-gpibt`` weight of the learned excess while training moves the fleet."""
    agents: tuple[int, ...] | None = None
    """Robot counts the episodes cycle through (None: the suite's, `SUITE_AGENTS`)."""
    seed: int = 0
    """Seed of the starts, targets and the planner's ties."""
    update: Literal["q-learning", "sarsa"] = "q-learning"
    """``q-learning``: the intended move (and the one made, if another) towards gamma x the best value of the cell
    reached (eq. 3.23); ``sarsa``: the move made towards gamma x the value of the move made next (what the
    fleet's moves actually took)."""

    def __post_init__(self) -> None:
        for name in ("episodes", "steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: must be a whole number >= 1, got {v!r}")
        if not 0 < self.alpha <= 1:
            raise ValueError(f"alpha: must be in (0, 1], got {self.alpha!r}")
        if not 0 < self.gamma < 1:
            raise ValueError(f"gamma: must be in (0, 1), got {self.gamma!r}")
        if not self.value > 0:
            raise ValueError(f"value: must be > 0, got {self.value!r}")
        if not self.q_weight >= 0:
            raise ValueError(f"q_weight: must be >= 0, got {self.q_weight!r}")
        if self.update not in ("q-learning", "sarsa"):
            raise ValueError(f"update: expected 'q-learning' or 'sarsa', got {self.update!r}")
        if self.agents is not None and (not self.agents or any(a < 1 for a in self.agents)):
            raise ValueError(f"agents: need robot counts >= 1, got {self.agents!r}")


def map_text(suite: str, map_name: str) -> list[str]:
    """The rows of a published map (POGEMA symbols), from the suite's maps.yaml."""
    import yaml

    from warehouse.pogema.bridge import suite_dir

    with open(suite_dir(suite) / "maps.yaml", encoding="utf-8") as fh:
        maps = yaml.safe_load(fh)
    if map_name not in maps:
        raise ValueError(f"map_name: the {suite} suite has no map {map_name!r}")
    return [row for row in str(maps[map_name]).splitlines() if row]


def target_cells(rows: Sequence[str]) -> list[Cell]:
    """Where POGEMA may put a target on this map (module docstring), in reading order."""
    marked = any("$" in row for row in rows)
    ok = "$." if marked else ".$@!"
    return [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch in ok]


def start_cells(rows: Sequence[str]) -> list[Cell]:
    """Where POGEMA may start an agent on this map: the ``@`` and ``.`` cells."""
    return [(r, c) for r, row in enumerate(rows) for c, ch in enumerate(row) if ch in "@."]


def free_of(rows: Sequence[str]) -> np.ndarray:
    """The map as the planner protocol takes it (True = traversable: every symbol but ``#``)."""
    return np.array([[ch != "#" for ch in row] for row in rows], dtype=bool)


def policy_layout(free: np.ndarray, targets: Sequence[Cell], name: str = "pogema") -> Layout:
    """The layout a map's policy is trained on: obstacles as shelves, the targets of the largest connected
    component as its destinations (module docstring)."""
    from warehouse.pogema.bridge import layout_from_free

    grid = np.asarray(free, dtype=bool)
    bare = layout_from_free(grid, name)
    targets = [t for t in targets if grid[t]]
    if not targets:
        raise ValueError("targets: none of them is a free cell of the map")
    comp = np.full(bare.n_cells, -1, np.int64)
    sizes: list[int] = []
    for t in targets:
        i = bare.index(t)
        if comp[i] < 0:
            reach = bare.distances_to(i) >= 0
            comp[reach] = len(sizes)
            sizes.append(int(reach.sum()))
    biggest = int(np.argmax(sizes))
    chosen = [t for t in targets if comp[bare.index(t)] == biggest]
    chars = [["." if v else "#" for v in row] for row in grid.tolist()]
    for k, (r, c) in enumerate(chosen):
        chars[r][c] = "D" if k == 0 else "G"
    return parse_layout("\n".join("".join(row) for row in chars), name)


def hyperparameters(cfg: TrainConfig) -> QLearningConfig:
    """The `QLearningConfig` a POGEMA policy records: cell x destination rows, 5 actions, the shortest-path start."""
    return QLearningConfig(alpha=cfg.alpha, gamma=cfg.gamma, epsilon_start=0.0, epsilon_end=0.0,
                           init="shortest-path", init_value=cfg.value, encoding="cell-dest", action_mask=True,
                           dynamic_mask=False, no_reversal=False, wait=True, wait_cost=0.0,
                           lifelong_episodes=cfg.episodes, lifelong_alpha=cfg.alpha)


def train_policy(layout: Layout, starts: Sequence[Cell], agents: Sequence[int], cfg: TrainConfig,
                 progress: Callable[[str], None] | None = None) -> Policy:
    """Train a table on `layout` in POGEMA's lifelong world (module docstring); `agents`: the robot counts."""
    from warehouse.encoding import StateEncoding
    from warehouse.planners.qgpibt import LearnedExcess, QGpibtConfig, QGpibtPlanner

    start = time.perf_counter()
    hp = hyperparameters(cfg)
    enc = StateEncoding.for_layout(hp.encoding, layout)
    q = initial_q_table(enc, layout, "shortest-path", cfg.value, cfg.gamma, 5)[None]
    dest_cells = np.array([layout.index(d) for d in layout.destinations], np.int64)
    home = layout.distances_to(int(dest_cells[0])) >= 0
    start_flat = np.array([layout.index(s) for s in starts if home[layout.index(s)]], np.int64)
    if start_flat.size < max(agents):
        raise ValueError(f"agents: {max(agents)} robots but the map has {start_flat.size} start cells")

    def policy_of(seconds: float, history: list[float]) -> Policy:
        pol = make_policy(q, layout, hp, strategy="pogema-lifelong", schedule=(cfg.episodes,), seed=cfg.seed,
                          robots=max(agents), humans=0, max_steps=cfg.steps, stage_success=[],
                          training_seconds=seconds, max_steps_source="POGEMA episode length")
        pol.metadata["pogema_training"] = {**asdict(cfg), "agents": list(agents),
                                           "throughput_per_episode": [round(x, 4) for x in history]}
        return pol

    policy = policy_of(0.0, [])
    learned = LearnedExcess(policy)
    table = learned.q  # the policy's table 0, updated in place
    gamma, value, alpha = cfg.gamma, cfg.value, cfg.alpha
    cand = learned.cand
    rng = np.random.default_rng([7, cfg.seed])
    history: list[float] = []
    for ep in range(cfg.episodes):
        n = int(agents[ep % len(agents)])
        planner = QGpibtPlanner(layout, QGpibtConfig(policy=policy, q_weight=cfg.q_weight, budget_ms=None),
                                np.random.default_rng([8, cfg.seed, ep]), learned=learned)
        planner.record_first = True
        pos = rng.choice(start_flat, n, replace=False)
        goal = dest_cells[rng.integers(dest_cells.size, size=n)]
        reached_total = 0
        pending = _Sarsa(learned, n, cfg)
        for _ in range(cfg.steps):
            nxt = np.asarray(planner.step_cells(pos.tolist(), goal.tolist()), np.int64)
            first = planner.first_choice
            dest = learned.dest_of[goal]
            idx = np.flatnonzero((goal != pos) & (dest >= 0))
            if cfg.update == "sarsa":
                pending.update(idx, pos, dest, nxt, goal)
            elif idx.size:
                c, d, to = pos[idx], dest[idx], nxt[idx]
                s = learned.rows(c, d)
                target = np.where(to == goal[idx], value, gamma * table[learned.rows(to, d)].max(axis=1))
                a_int = np.argmax(cand[c] == first[idx][:, None], axis=1)
                a_exe = np.argmax(cand[c] == to[:, None], axis=1)
                ok = cand[c, a_int] == first[idx]  # a robot with no candidate has nothing intended
                table[s[ok], a_int[ok]] += alpha * (target[ok] - table[s[ok], a_int[ok]])
                other = a_exe != a_int
                table[s[other], a_exe[other]] += alpha * (target[other] - table[s[other], a_exe[other]])
                for keep, a in ((ok, a_int), (np.ones_like(ok), a_exe)):  # no move worth more than on an empty floor
                    ceiling = value * gamma ** learned.dist[d[keep], cand[c[keep], a[keep]]]
                    table[s[keep], a[keep]] = np.minimum(table[s[keep], a[keep]], ceiling)
                learned.refresh(c, d)
            got = np.flatnonzero(nxt == goal)
            reached_total += got.size
            pos = nxt
            goal = goal.copy()
            goal[got] = dest_cells[rng.integers(dest_cells.size, size=got.size)]
        history.append(reached_total / cfg.steps)
        if progress is not None:
            progress(f"  episode {ep + 1}/{cfg.episodes}: {n} robots, throughput {history[-1]:.3f} "
                     f"({time.perf_counter() - start:.0f} s)")
    return policy_of(time.perf_counter() - start, history)


class _Sarsa:
    """The ``sarsa`` update: each robot's executed move, towards gamma x the value of the move it made next
    (``V`` when the move reached its target), one tick late; a robot whose leg ended starts afresh."""

    def __init__(self, learned: Any, n: int, cfg: TrainConfig) -> None:
        self.le, self.cfg = learned, cfg
        self.row = np.full(n, -1, np.int64)
        self.act = np.zeros(n, np.int64)
        self.cell = np.zeros(n, np.int64)
        self.dest = np.zeros(n, np.int64)

    def _set(self, rows: np.ndarray, acts: np.ndarray, cells: np.ndarray, dests: np.ndarray,
             target: np.ndarray) -> None:
        le, cfg = self.le, self.cfg
        q = le.q
        q[rows, acts] += cfg.alpha * (target - q[rows, acts])
        ceiling = cfg.value * cfg.gamma ** le.dist[dests, le.cand[cells, acts]]  # never above the empty floor
        q[rows, acts] = np.minimum(q[rows, acts], ceiling)
        le.refresh(cells, dests)

    def update(self, idx: np.ndarray, pos: np.ndarray, dest: np.ndarray, nxt: np.ndarray, goal: np.ndarray) -> None:
        le = self.le
        c, d, to = pos[idx], dest[idx], nxt[idx]
        rows = le.rows(c, d)
        acts = np.argmax(le.cand[c] == to[:, None], axis=1)
        busy = np.zeros(pos.size, np.bool_)
        busy[idx] = True
        self.row[~busy] = -1
        late = self.row[idx] >= 0
        j = idx[late]
        if j.size:
            self._set(self.row[j], self.act[j], self.cell[j], self.dest[j],
                      self.cfg.gamma * le.q[rows[late], acts[late]])
        done = to == goal[idx]
        if done.any():
            self._set(rows[done], acts[done], c[done], d[done], np.full(int(done.sum()), self.cfg.value))
        self.row[idx] = np.where(done, -1, rows)
        self.act[idx], self.cell[idx], self.dest[idx] = acts, c, d


def policy_path(policy_dir: str | Path, suite: str, map_name: str) -> Path:
    return Path(policy_dir) / f"{suite}-{map_name}.npz"


def ensure_policy(policy_dir: str | Path, suite: str, map_name: str, cfg: TrainConfig | None = None,
                  progress: Callable[[str], None] | None = None) -> tuple[Path, float | None]:
    """The map's policy file in `policy_dir`, trained now if missing: (path, training seconds or None if cached).

    A cached file must be for this map's layout and trained with `cfg`, else ValueError names the difference."""
    cfg = TrainConfig() if cfg is None else cfg
    rows = map_text(suite, map_name)
    layout = policy_layout(free_of(rows), target_cells(rows), map_name)
    agents = cfg.agents if cfg.agents is not None else SUITE_AGENTS[suite]
    path = policy_path(policy_dir, suite, map_name)
    want: dict[str, Any] = {**asdict(cfg), "agents": list(agents)}
    if path.exists():
        policy = load_policy(path, layout)
        got = dict(policy.metadata.get("pogema_training", {}))
        got.pop("throughput_per_episode", None)
        got = {k: list(v) if isinstance(v, tuple) else v for k, v in got.items()}
        want_cmp = {k: list(v) if isinstance(v, tuple) else v for k, v in want.items()}
        if got != want_cmp:
            diff = sorted(k for k in set(got) | set(want_cmp) if got.get(k) != want_cmp.get(k))
            raise ValueError(f"{path}: trained with other options ({', '.join(diff)}); remove it or use another "
                             "--policy-dir")
        return path, None
    if progress is not None:
        progress(f"training a policy for {suite} {map_name} ({cfg.episodes} episodes of {cfg.steps} ticks)")
    policy = train_policy(layout, start_cells(rows), agents, cfg, progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    policy.save(tmp)
    tmp.replace(path)
    return path, float(policy.metadata["training_seconds"])
