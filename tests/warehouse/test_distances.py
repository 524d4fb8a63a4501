"""The shared distance cache (`warehouse.distances`): exact rows, bounded by bytes, shared, the dispatch rule."""

from importlib import resources

import numpy as np
import pytest

from warehouse import distances as wd
from warehouse.layout import _bfs, default_layout, parse_layout


def _big() -> object:
    return parse_layout(resources.files("warehouse").joinpath("layouts/big_64.txt").read_text())


def test_rows_are_the_breadth_first_distances():
    lay = _big()
    cache = wd.DistanceCache(lay.neighbour_array, lay.shelf_mask)
    assert cache.dtype == np.uint16 and cache.row_bytes == 2 * len(lay.free_cells)
    for goal in lay.free_cells[::97]:
        ref = _bfs(lay, goal)
        assert cache.full(goal).tolist() == ref.tolist() == lay.distances_to(goal).tolist()
        cell = lay.free_cells[-1]
        assert cache.distance(goal, cell) == int(ref[cell])
    shelf = lay.index(next(iter(lay.shelves)))
    assert cache.distance(lay.free_cells[0], shelf) == -1


def test_unreachable_cells_and_a_wide_floor_use_int32():
    from warehouse.planners.base import layout_from_free

    lay = layout_from_free(np.array([[1, 1, 0, 1, 1], [1, 1, 0, 1, 1]], np.bool_))  # two rooms, no door
    cache = wd.DistanceCache(lay.neighbour_array, lay.shelf_mask)
    row = cache.full(lay.index((0, 4)))
    assert row[lay.index((0, 0))] == -1 and row[lay.index((1, 3))] == 2 and row[lay.index((0, 2))] == -1
    assert row.tolist() == _bfs(lay, lay.index((0, 4))).tolist()
    assert cache.distance(lay.index((0, 4)), lay.index((1, 0))) == -1
    nbrs = np.full((70000, 4), -1, np.int64)  # no shelves: 70,000 free cells do not fit uint16
    assert wd.DistanceCache(nbrs, np.zeros(70000, np.bool_), max_bytes=1 << 20).dtype == np.int32


def test_the_cache_stays_within_its_bytes_and_evicts_least_recently_used():
    lay = _big()
    free = np.array(lay.free_cells)
    row_bytes = 2 * free.shape[0]
    cache = wd.DistanceCache(lay.neighbour_array, lay.shelf_mask, max_bytes=5 * row_bytes)
    assert cache.max_rows == 5
    for g in free[:5]:
        cache.rows([g])
    assert (cache.hits, cache.misses) == (0, 5)
    cache.rows([free[0]])  # free[0] is now the most recently used
    assert (cache.hits, cache.misses) == (1, 5)
    cache.rows([free[5]])  # evicts free[1], the least recently used
    assert cache.table.shape[0] == 5 and cache.table.nbytes <= 5 * row_bytes
    cache.rows([free[0]])
    assert cache.misses == 6
    cache.rows([free[1]])
    assert cache.misses == 7
    # one call needing more goals than fit grows the cache for that call; every row is exact
    rows = cache.rows(free[10:20])
    assert cache.table.shape[0] >= 10
    for g, r in zip(free[10:20].tolist(), rows.tolist(), strict=True):
        ref = _bfs(lay, g)[free]
        assert cache.table[r].astype(np.int64).tolist() == np.where(ref < 0, 0xFFFF, ref).tolist()
    stats = cache.stats()
    assert stats["misses"] == cache.misses and 0 < stats["hit_rate"] < 1 and stats["bfs_ms_per_goal"] > 0


def test_one_cache_per_layout_and_bad_input():
    lay = default_layout()
    assert wd.DistanceCache.for_layout(lay) is wd.DistanceCache.for_layout(lay)
    cache = wd.DistanceCache.for_layout(lay)
    shelf = lay.index(next(iter(lay.shelves)))
    before = (cache.hits, cache.misses)
    with pytest.raises(ValueError, match=rf"goals\[1\]: cell {shelf} is not a floor cell"):
        cache.rows([lay.free_cells[0], shelf])
    with pytest.raises(ValueError, match=r"goals\[0\]: cell -3 is not a floor cell"):
        cache.rows([-3])
    assert (cache.hits, cache.misses) == before
    with pytest.raises(ValueError, match="max_bytes: must be a whole number of bytes >= 1"):
        wd.DistanceCache(lay.neighbour_array, lay.shelf_mask, max_bytes=0)


def test_the_budget_setting(monkeypatch):
    monkeypatch.setenv(wd.CACHE_ENV, "2")
    assert wd.default_cache_bytes() == 2 << 20
    monkeypatch.setenv(wd.CACHE_ENV, "lots")
    with pytest.raises(ValueError, match="WAREHOUSE_DISTANCE_CACHE_MIB: expected a number of MiB, got 'lots'"):
        wd.default_cache_bytes()
    monkeypatch.setenv(wd.CACHE_ENV, "0")
    with pytest.raises(ValueError, match="must be more than 0 MiB"):
        wd.default_cache_bytes()
    monkeypatch.delenv(wd.CACHE_ENV)
    assert wd.default_cache_bytes() == wd.DEFAULT_CACHE_BYTES == 1 << 30


def test_nearest_in_order_is_the_dispatch_rule():
    """Each task in turn takes the nearest robot not yet taken (unreachable last, ties: lower index)."""
    lay = _big()
    cache = wd.DistanceCache(lay.neighbour_array, lay.shelf_mask)
    rng = np.random.default_rng(4)
    free = np.array(lay.free_cells)
    for _ in range(20):
        cells = rng.choice(free, size=int(rng.integers(1, 30)), replace=False)
        desks = rng.choice(free, size=int(rng.integers(1, 40)))
        rows = cache.rows(desks)
        got = wd.nearest_in_order(cache.table, rows, cache.col, cache.unreachable, cells).tolist()
        idle = list(range(len(cells)))
        want = []
        for d in desks.tolist():
            if not idle:
                want.append(-1)
                continue
            dist = _bfs(lay, d)
            best = min(idle, key=lambda i: (dist[cells[i]] if dist[cells[i]] >= 0 else 1 << 30, i))
            idle.remove(best)
            want.append(best)
        assert got == want
