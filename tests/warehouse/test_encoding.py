import numpy as np

from warehouse.encoding import StateEncoding, stage_has_dynamic_obstacles
from warehouse.layout import default_layout


def test_default_encoding_size_and_round_trip():
    lay = default_layout()
    enc = StateEncoding.for_layout("cell-dest-occ4", lay)
    assert enc.n_states == 21 * 21 * 6 * 16 == 42_336
    seen = set()
    for cell in (0, 17, 440):
        for dest in range(6):
            for occ in (0, 5, 15):
                s = enc.encode(cell, dest, occ)
                assert enc.decode(s) == (cell, dest, occ)
                seen.add(s)
    assert len(seen) == 3 * 6 * 3
    assert enc.version == "cell-dest-occ4/v1"


def test_faithful_encoding_ignores_occupancy():
    enc = StateEncoding.for_layout("cell-dest", default_layout())
    assert enc.n_states == 441 * 6
    assert enc.encode(10, 2, 9) == enc.encode(10, 2, 0)


def test_stage_mapping_sends_dynamic_states_to_static_ones():
    enc = StateEncoding.for_layout("cell-dest-occ4", default_layout())
    m = enc.stage_mapping(source_dynamic=False, target_dynamic=True)
    s = enc.encode(100, 3, 11)
    assert m[s] == enc.encode(100, 3, 0)
    ident = enc.stage_mapping(source_dynamic=True, target_dynamic=True)
    assert np.array_equal(ident, np.arange(enc.n_states))
    assert stage_has_dynamic_obstacles(3) and stage_has_dynamic_obstacles(4)
    assert not stage_has_dynamic_obstacles(2) and stage_has_dynamic_obstacles(2, robots=2)
