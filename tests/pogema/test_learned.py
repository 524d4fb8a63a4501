"""Policies for POGEMA's maps (`warehouse.pogema.learned`) and the qtable planners through the bridge.

The end-to-end test needs the POGEMA 1.3.0 environment (built once under the user's cache) and is skipped,
with the build error as the reason, where it cannot be built."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from warehouse.pogema import bridge
from warehouse.pogema.bridge import Instance
from warehouse.pogema.learned import (
    TrainConfig,
    ensure_policy,
    free_of,
    map_text,
    policy_layout,
    start_cells,
    target_cells,
)
from warehouse.pogema.venv import VenvError, ensure_venv
from warehouse.policy import load_policy

TINY = TrainConfig(episodes=2, steps=24, agents=(8,))
RANDOM_000 = "validation-random-seed-000"


def test_the_destinations_cover_every_cell_a_target_can_be_on():
    rows = map_text("warehouse", "wfi_warehouse")
    targets = target_cells(rows)
    assert len(targets) == 480 and all(rows[r][c] == "$" for r, c in targets)  # the cells beside the shelves
    assert all(rows[r][c] == "@" for r, c in start_cells(rows))
    layout = policy_layout(free_of(rows), targets)
    assert set(layout.destinations) == set(targets) and not layout.shelves & set(targets)
    rows = map_text("random", RANDOM_000)  # no '$': every free cell of the component
    layout = policy_layout(free_of(rows), target_cells(rows))
    free = free_of(rows)
    assert set(layout.destinations) <= {tuple(c) for c in np.argwhere(free).tolist()}
    assert len(layout.destinations) > 0.9 * free.sum()
    with pytest.raises(ValueError, match="no map 'nope'"):
        map_text("random", "nope")


def test_a_policy_is_trained_once_per_map_and_a_different_one_is_refused(tmp_path):
    path, seconds = ensure_policy(tmp_path, "random", RANDOM_000, TINY)
    assert path.name == f"random-{RANDOM_000}.npz" and seconds is not None and seconds > 0
    policy = load_policy(path)
    meta = policy.metadata["pogema_training"]
    assert meta["episodes"] == 2 and meta["agents"] == [8] and len(meta["throughput_per_episode"]) == 2
    learned = policy.q_tables[0]
    assert np.all(learned <= TrainConfig().value)
    assert ensure_policy(tmp_path, "random", RANDOM_000, TINY) == (path, None)  # cached
    with pytest.raises(ValueError, match=r"trained with other options \(episodes\)"):
        ensure_policy(tmp_path, "random", RANDOM_000, TrainConfig(episodes=3, steps=24, agents=(8,)))


def test_sarsa_training_keeps_values_under_the_empty_floor_and_learns_something(tmp_path):
    cfg = TrainConfig(episodes=2, steps=24, agents=(24,), update="sarsa")
    path, _ = ensure_policy(tmp_path, "random", RANDOM_000, cfg)
    policy = load_policy(path)
    from warehouse.planners.qgpibt import LearnedExcess

    excess = LearnedExcess(policy).excess
    assert excess.min() >= 0 and excess.max() > 0  # 24 robots on 356 cells queue somewhere
    with pytest.raises(ValueError, match="update: expected 'q-learning' or 'sarsa'"):
        TrainConfig(update="td")


@pytest.fixture(scope="module")
def pogema_python() -> str:
    try:
        return str(ensure_venv(lambda line: print(line, file=sys.stderr)))
    except VenvError as exc:
        pytest.skip(f"the POGEMA 1.3.0 environment cannot be built here: {exc}")


@pytest.mark.parametrize("planner", ["qtable-gpibt:budget_ms=None", "qtable"])
def test_the_qtable_planners_on_one_random_instance_end_to_end(pogema_python, tmp_path, planner):
    path, _ = ensure_policy(tmp_path, "random", RANDOM_000, TINY)
    inst = Instance("random", RANDOM_000, 0, 8, planner, pogema_python, steps=48, policy=str(path))
    r = bridge.run_instance(inst)
    assert r.steps == 48 and r.refused_moves == 0 and r.planner == planner
    assert 0 < r.avg_throughput <= r.ceiling_throughput
    other, _ = ensure_policy(tmp_path / "w", "random", "validation-random-seed-001", TINY)
    with pytest.raises(bridge.BridgeError, match="differs from the layout the policy was trained on|shape"):
        bridge.run_instance(Instance("random", RANDOM_000, 0, 8, planner, pogema_python, steps=8, policy=str(other)))
