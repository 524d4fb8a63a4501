"""experiments.fleet_schedule: each variant's schedule, and bad options refused (the runs themselves are long)."""

import math
from importlib import resources
from pathlib import Path

import pytest

from warehouse.layout import parse_layout
from warehouse.limits import map_schedule

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def fleet_schedule(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `experiments` lives
    from experiments import fleet_schedule

    return fleet_schedule


def test_each_variant_shortens_what_it_names(fleet_schedule):
    blocks = parse_layout(resources.files("warehouse").joinpath("layouts/blocks_56.txt").read_text(), name="blocks_56")
    mapped, _ = map_schedule((900, 1400, 1800, 1900), blocks)
    s4 = math.ceil(mapped[3] * 8 / 30)
    got = {v: fleet_schedule.variant_schedule(blocks, v) for v in fleet_schedule.VARIANTS}
    assert got["map"] == (mapped, 300)
    assert got["fleet"] == ((*mapped[:3], s4), math.ceil(300 * 16 / 30))
    assert got["fleet8"] == ((*mapped[:3], s4), math.ceil(300 * 8 / 30))
    assert got["stage4"] == ((*mapped[:3], s4), 300)
    assert got["lifelong8"] == (mapped, math.ceil(300 * 8 / 30))


def test_unknown_variants_are_refused(fleet_schedule, capsys):
    with pytest.raises(SystemExit):
        fleet_schedule.main(["--variants", "map,half", "--out", ""])
    assert "--variants: unknown half" in capsys.readouterr().err
