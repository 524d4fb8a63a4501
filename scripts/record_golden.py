"""Record (or check) the golden transitions and Q-tables in tests/data/golden/.

    .venv/bin/python scripts/record_golden.py            # re-record every case
    .venv/bin/python scripts/record_golden.py --check    # compare against the stored files

The files pin what the simulation and the learner do for fixed seeds: for
every stage (1–4), with and without humans, in the tuned and the faithful
configuration, a short ε-greedy training run (every tick's positions,
humans, legs, contested bits, actions, rewards and each episode's outcome)
and its final Q-tables; a greedy evaluation of those tables; short
curriculum runs of all six Table 12 strategies; exploring starts; and the
PettingZoo env stepped with random actions. `tests/warehouse/test_golden.py`
replays every case and asserts the same numbers, bit for bit.

Configurations: ``tuned`` (the default, with the wait action in the stages
with dynamic obstacles), ``tuned4`` (the same with the four moves: the files
recorded before the wait action, renamed, unchanged bit for bit) and
``faithful``. Exploring starts, the shortest-path run and the full-schedule
tl-cl case use ``tuned4``; ``env_s4_wait`` steps the env with the wait.
Re-record only the cases whose rules changed, e.g. ``--only _tuned_``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curricula.manager import CurriculumManager  # noqa: E402
from curricula.stages import STRATEGY_NAMES, make_strategy  # noqa: E402
from warehouse.encoding import StateEncoding  # noqa: E402
from warehouse.qlearning import (  # noqa: E402
    FAITHFUL,
    TUNED,
    TUNED4,
    QLearningConfig,
    initial_q_table,
    run_episodes,
    stage_action_count,
)
from warehouse.sim import WarehouseConfig  # noqa: E402

GOLDEN = ROOT / "tests" / "data" / "golden"
CONFIGS: dict[str, QLearningConfig] = {"tuned": TUNED, "tuned4": TUNED4, "faithful": FAITHFUL}
EPISODES = 25
CURRICULUM = (100, 150, 200, 250)


def _sparse(tables: np.ndarray) -> dict[str, np.ndarray]:
    """Q-tables as their shape, the flat indices of nonzero entries and their values (small files)."""
    flat = tables.reshape(-1)
    idx = np.flatnonzero(flat)
    return {"q_shape": np.array(tables.shape), "q_index": idx.astype(np.int64), "q_value": flat[idx]}


def dense(data: Any) -> np.ndarray:
    """The Q-tables a golden file holds."""
    q = np.zeros(int(np.prod(data["q_shape"])), dtype=np.float64)
    q[data["q_index"]] = data["q_value"]
    return q.reshape(tuple(data["q_shape"]))


def episode_cases() -> list[tuple[str, str, WarehouseConfig, int]]:
    """(name, config name, environment, seed) of every short training run."""
    cases = []
    for cfg_name in CONFIGS:
        for stage in (1, 2, 3, 4):
            humans_opts: tuple[int | None, ...] = (None, 0) if stage >= 3 else (None,)
            for humans in humans_opts:
                tag = "humans" if humans is None and stage >= 3 else "nohumans"
                env = WarehouseConfig(stage=stage, humans=humans)  # type: ignore[arg-type]
                cases.append((f"episodes_{cfg_name}_s{stage}_{tag}", cfg_name, env, 7 + stage))
        cases.append((f"episodes_{cfg_name}_s2_robots2", cfg_name, WarehouseConfig(stage=2, robots=2), 21))
        cases.append((f"episodes_{cfg_name}_s3_robots3", cfg_name, WarehouseConfig(stage=3, robots=3), 22))
    return cases


def record_episodes(env: WarehouseConfig, hp: QLearningConfig, tables: np.ndarray, seed: int, learn: bool,
                    episodes: int) -> dict[str, np.ndarray]:
    """Run `episodes` episodes and return every tick and outcome as arrays."""
    n = env.n_robots
    ticks: dict[str, list[Any]] = {k: [] for k in ("pos", "active", "leg", "dest", "bits", "humans", "t")}
    steps: dict[str, list[Any]] = {"actions": [], "rewards": []}

    def on_tick(sim: Any) -> None:
        ticks["pos"].append(list(sim.pos))
        ticks["active"].append(list(sim.active))
        ticks["leg"].append(list(sim.leg))
        ticks["dest"].append([sim.destination(i) for i in range(n)])
        ticks["bits"].append([sim.occupancy_bits(i) if sim.active[i] else -1 for i in range(n)])
        ticks["humans"].append(list(sim.humans))
        ticks["t"].append(sim.t)

    def on_step(sim: Any, actions: list[int], rewards: list[float]) -> None:
        steps["actions"].append(list(actions))
        steps["rewards"].append(list(rewards))

    table_of = list(range(len(tables))) if len(tables) == n else [0] * n
    stats = run_episodes(tables, table_of, env, hp, episodes, np.random.default_rng([0, seed]), learn=learn,
                         on_tick=on_tick, on_step=on_step)
    out = {k: np.array(v) for k, v in ticks.items()}
    out.update({k: np.array(v) for k, v in steps.items()})
    out["ep_success"] = np.array([s.success for s in stats])
    out["ep_deliveries"] = np.array([s.deliveries for s in stats])
    out["ep_collisions"] = np.array([s.collisions for s in stats])
    out["ep_steps"] = np.array([s.steps for s in stats])
    out["ep_agent_steps"] = np.array([s.agent_steps for s in stats])
    out["ep_truncated"] = np.array([s.truncated for s in stats])
    return out


def case_episodes(cfg_name: str, env: WarehouseConfig, seed: int) -> dict[str, np.ndarray]:
    hp = CONFIGS[cfg_name]
    if stage_action_count(hp, env.stage, env.n_robots) > env.n_actions:  # as CurriculumManager.env_config
        env = replace(env, wait=True, wait_cost=hp.wait_cost)
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    base = initial_q_table(enc, env.layout, hp.init, hp.init_value, hp.gamma, env.n_actions)
    tables = np.stack([base] * env.n_robots)
    out = record_episodes(env, hp, tables, seed, True, EPISODES)
    greedy = record_episodes(env, hp, tables.copy(), seed + 100, False, 5)
    out.update({f"greedy_{k}": v for k, v in greedy.items()})
    out.update(_sparse(tables))
    return out


def case_curriculum(cfg_name: str, strategy: str, seed: int) -> dict[str, np.ndarray]:
    hp = CONFIGS[cfg_name]
    strat = make_strategy(strategy, CURRICULUM[: len(make_strategy(strategy).stages)] if strategy not in ("rl", "tl")
                          else ((120,) if strategy == "rl" else (60, 60)))
    result = CurriculumManager(hp=hp, seed=seed).run(strat)
    out = _sparse(result.tables)
    out["curve"] = result.curve
    out["agent_steps"] = np.array([s.agent_steps for s in result.stages])
    return out


def case_exploring(seed: int) -> dict[str, np.ndarray]:
    hp = replace(TUNED4, exploring_starts=3)
    env = WarehouseConfig(stage=4)
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    tables = np.stack([initial_q_table(enc, env.layout, hp.init, hp.init_value, hp.gamma)] * env.n_robots)
    out = record_episodes(env, hp, tables, seed, True, 12)
    out.update(_sparse(tables))
    return out


def case_shortest_path(seed: int) -> dict[str, np.ndarray]:
    hp = replace(TUNED4, init="shortest-path", alpha_end=0.05)
    result = CurriculumManager(hp=hp, seed=seed).run(make_strategy("tl-cl", CURRICULUM))
    out = _sparse(result.tables)
    out["curve"] = result.curve
    return out


def case_env(stage: int, seed: int, steps: int = 120, wait: bool = False) -> dict[str, np.ndarray]:
    """The PettingZoo env stepped with seeded random masked actions (resets when the episode ends)."""
    from warehouse.env import WarehouseEnv

    env = WarehouseEnv(WarehouseConfig(stage=stage, wait=wait))  # type: ignore[arg-type]
    act_rng = np.random.default_rng(seed + 1000)
    obs, _ = env.reset(seed=seed)
    n = len(env.possible_agents)
    rec: dict[str, list[Any]] = {k: [] for k in ("state", "mask", "view", "reward", "term", "trunc", "live", "humans")}

    def put(obs: dict[str, Any], rewards: dict[str, float], terms: dict[str, bool], truncs: dict[str, bool]) -> None:
        state, mask, view = [-1] * n, np.zeros((n, env.config.n_actions), np.int8), np.zeros((n, *env.observation_space("robot_0")["local_view"].shape), np.int8)
        reward, term, trunc, live = [0.0] * n, [False] * n, [False] * n, [False] * n
        for a, o in obs.items():
            i = env.agent_index[a]
            state[i], mask[i], view[i], live[i] = int(o["state"]), o["action_mask"], o["local_view"], True
            reward[i], term[i], trunc[i] = rewards.get(a, 0.0), terms.get(a, False), truncs.get(a, False)
        for k, v in (("state", state), ("mask", mask), ("view", view), ("reward", reward), ("term", term),
                     ("trunc", trunc), ("live", live), ("humans", list(env.sim.humans))):
            rec[k].append(v)

    put(obs, {}, {}, {})
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
            put(obs, {}, {}, {})
            continue
        actions = {}
        for a in env.agents:
            allowed = np.flatnonzero(obs[a]["action_mask"])
            actions[a] = int(allowed[act_rng.integers(len(allowed))]) if len(allowed) else 0
        obs, rewards, terms, truncs, _ = env.step(actions)
        put(obs, rewards, terms, truncs)
    return {k: np.array(v) for k, v in rec.items()}


def all_cases() -> dict[str, Callable[[], dict[str, np.ndarray]]]:
    cases: dict[str, Callable[[], dict[str, np.ndarray]]] = {}
    for name, cfg_name, env, seed in episode_cases():
        cases[name] = lambda c=cfg_name, e=env, s=seed: case_episodes(c, e, s)  # type: ignore[misc]
    for cfg_name in CONFIGS:
        for strategy in STRATEGY_NAMES:
            cases[f"curriculum_{cfg_name}_{strategy}"] = lambda c=cfg_name, s=strategy: case_curriculum(c, s, 5)  # type: ignore[misc]
    cases["curriculum_tuned4_tl-cl_thesis"] = lambda: _sparse(
        CurriculumManager(hp=TUNED4, seed=0).run(make_strategy("tl-cl")).tables)
    cases["exploring_starts"] = lambda: case_exploring(31)
    cases["shortest_path_alpha_decay"] = lambda: case_shortest_path(4)
    for stage in (1, 2, 3, 4):
        cases[f"env_s{stage}"] = lambda st=stage: case_env(st, 40 + st)  # type: ignore[misc]
    cases["env_s4_wait"] = lambda: case_env(4, 44, wait=True)
    return cases


def compare(name: str, got: dict[str, np.ndarray], want: Any) -> list[str]:
    """Differences between a fresh run and a stored case, one line each (empty: identical)."""
    problems = []
    if set(got) != set(want.files):
        problems.append(f"{name}: keys differ: {sorted(set(got) ^ set(want.files))}")
    for k in sorted(set(got) & set(want.files)):
        a, b = np.asarray(got[k]), want[k]
        if a.shape != b.shape or not np.array_equal(a, b):
            problems.append(f"{name}: {k} differs (shapes {a.shape} vs {b.shape})")
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="compare against the stored files instead of writing")
    ap.add_argument("--only", default="", help="only cases whose name contains this")
    args = ap.parse_args()
    GOLDEN.mkdir(parents=True, exist_ok=True)
    bad = []
    for name, make in all_cases().items():
        if args.only not in name:
            continue
        got = make()
        path = GOLDEN / f"{name}.npz"
        if args.check:
            with np.load(path) as want:
                bad += compare(name, got, want)
        else:
            np.savez_compressed(path, **got)
            print(f"{name}: {path.stat().st_size / 1024:.0f} KiB")
    if args.check:
        print("\n".join(bad) if bad else "all golden cases identical")
        sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
