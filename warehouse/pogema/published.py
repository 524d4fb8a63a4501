"""The published per-instance results of the POGEMA lifelong benchmark, and their means.

Each ``ALGORITHM.json`` in a suite's data folder (`warehouse.pogema.bridge.
SUITES`) holds one record per instance: ``metrics.avg_throughput`` and
``env_grid_search`` (``seed`` and ``num_agents`` on the warehouse, ``map_name``
and ``num_agents`` on the random maps). The instances the suite defines are
the ones its RHCR file covers (every published algorithm has them, MATS-LP
only seeds 0-49 on the warehouse).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from warehouse.pogema.bridge import SUITES, suite_dir

REFERENCE = "RHCR"
"""The algorithm whose file lists the suite's instances."""


@dataclass(frozen=True, order=True)
class Key:
    """One instance: map, seed and agent count."""

    map_name: str
    seed: int
    num_agents: int


def algorithms(suite: str) -> list[str]:
    """Names of the published algorithms of `suite` (its JSON files), sorted."""
    return sorted(p.stem for p in suite_dir(suite).glob("*.json"))


def load(suite: str, algorithm: str, folder: Path | None = None) -> dict[Key, float]:
    """``avg_throughput`` per instance of one algorithm's file; a duplicate instance is an error."""
    path = (folder or suite_dir(suite)) / f"{algorithm}.json"
    try:
        records = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it: {exc.strerror}") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    fixed = SUITES[suite]
    out: dict[Key, float] = {}
    for k, rec in enumerate(records):
        try:
            grid = rec["env_grid_search"]
            key = Key(str(grid.get("map_name", fixed["map_name"])), int(grid.get("seed", fixed["seed"])),
                      int(grid["num_agents"]))
            value = float(rec["metrics"]["avg_throughput"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{path}: record {k} has no env_grid_search.num_agents / metrics.avg_throughput "
                             f"(or its map or seed): {str(rec)[:200]}") from None
        if key in out:
            raise ValueError(f"{path}: record {k} repeats the instance {key}")
        out[key] = value
    return out


def instances(suite: str) -> list[Key]:
    """Every instance the suite defines (`REFERENCE`'s file), sorted by map, seed, agent count."""
    return sorted(load(suite, REFERENCE))


def means(suite: str, keys: Iterable[Key]) -> dict[str, dict[int, float | None]]:
    """Per algorithm, per agent count: the mean ``avg_throughput`` over `keys` of that agent count,
    or None when the algorithm's file lacks one of them (a mean over other instances would not compare)."""
    by_agents: dict[int, list[Key]] = {}
    for key in keys:
        by_agents.setdefault(key.num_agents, []).append(key)
    out: dict[str, dict[int, float | None]] = {}
    for name in algorithms(suite):
        table = load(suite, name)
        out[name] = {}
        for agents, ks in sorted(by_agents.items()):
            values = [table.get(k) for k in ks]
            out[name][agents] = None if any(v is None for v in values) else statistics.fmean(
                v for v in values if v is not None)
    return out
