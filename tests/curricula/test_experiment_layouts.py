"""Table 12 repetitions on another layout: the map's schedule, the layout in the cache key, config lists."""

import pytest

from curricula.experiments import CONFIGS, parse_configs, run_repetition, table12_repetitions
from curricula.sweeps import cache_key
from curricula.train import default_schedule
from warehouse.layout import LayoutError, default_layout, resolve_layout


def test_default_layout_repetitions_are_unchanged():
    none = table12_repetitions(1, ["tuned"])
    default = table12_repetitions(1, ["tuned"], layout=default_layout())
    assert none == default
    assert none[0].episodes == (900, 1400, 1800, 1900) and none[0].layout_text == "" and none[0].layout == "default"


def test_other_layout_takes_the_map_schedule_and_changes_the_cache_key():
    aisles = resolve_layout("aisles_31")
    reps = table12_repetitions(1, ["tuned"], layout=aisles)
    for rep in reps:
        assert rep.layout == "aisles_31" and rep.layout_text == aisles.text
        assert rep.episodes == default_schedule(aisles, rep.strategy)[0].schedule
    assert reps[0].episodes == (2088, 3247, 4175, 4407)  # 900,1400,1800,1900 x 109/47, rounded up
    plain = table12_repetitions(1, ["tuned"])
    pockets = table12_repetitions(1, ["tuned"], layout=resolve_layout("pockets_21"))
    keys = {cache_key(run_repetition, r[0]) for r in (plain, pockets, reps)}
    assert len(keys) == 3
    assert plain[0].episodes == (900, 1400, 1800, 1900)
    assert pockets[0].episodes == (1207, 1877, 2413, 2547)  # L = 63 on pockets_21: x63/47, rounded up


def test_repetition_trains_and_evaluates_on_its_layout():
    rep = table12_repetitions(1, ["tuned"], scale=0.01, strategies=["rl"], layout=resolve_layout("aisles_31"))[0]
    res = run_repetition(rep)
    assert res.layout == "aisles_31" and res.max_steps == 327 and res.mean_steps > 200


def test_parse_configs():
    assert parse_configs("both") == ["tuned", "faithful"]
    assert parse_configs("faithful, tuned,faithful") == ["faithful", "tuned"]
    assert parse_configs(",".join(CONFIGS)) == list(CONFIGS)  # every name in CONFIGS works
    with pytest.raises(ValueError, match="unknown configuration 'nope'"):
        parse_configs("tuned,nope")
    with pytest.raises(ValueError, match="no configuration"):
        parse_configs(" , ")


def test_resolve_layout():
    assert resolve_layout(None) == default_layout() and resolve_layout("default") == default_layout()
    assert resolve_layout("pockets_21").name == "pockets_21"
    with pytest.raises(LayoutError, match="--layout: 'nope' is neither a built-in layout"):
        resolve_layout("nope")
