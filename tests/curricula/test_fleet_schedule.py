"""A shared table's stage 4 and lifelong stage are shortened by the fleet (warehouse.limits.fleet_scale);
the faithful configuration, fleets of up to 8 robots and one table per robot keep the map's schedule."""

import math
from importlib import resources

import pytest

from curricula.train import (
    default_lifelong_stage,
    default_schedule,
    default_table_sharing,
    fleet_schedule,
)
from warehouse.cli import build_parser
from warehouse.cli.train import configure
from warehouse.layout import default_layout, parse_layout
from warehouse.limits import fleet_scale, map_schedule
from warehouse.qlearning import FAITHFUL, TUNED, TUNED4


def builtin(name):
    return parse_layout(resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text(), name=name)


def test_the_scale_is_8_over_the_robots_of_a_shared_table_above_8():
    big = builtin("big_64")
    assert fleet_scale(big) == pytest.approx(8 / 50)
    assert fleet_scale(big, shared=False) == 1.0
    assert fleet_scale(big, robots=8) == 1.0 and fleet_scale(big, robots=9) == pytest.approx(8 / 9)
    assert fleet_scale(big, fleet=16) == pytest.approx(16 / 50)
    assert fleet_scale(builtin("cross_41")) == 1.0  # 8 robots
    assert fleet_scale(default_layout()) == 1.0


def test_only_stage_4_of_the_map_schedule_is_shortened():
    big = builtin("big_64")
    mapped, factor = map_schedule((900, 1400, 1800, 1900), big)
    strat, source, got = default_schedule(big, "tl-cl", shared=True)
    assert strat.schedule == (*mapped[:3], math.ceil(mapped[3] * 8 / 50)) == (4500, 7000, 9000, 1520)
    assert got == factor == 5.0
    assert source == ("map: thesis schedule x max(1, L / 47), L = 235: x5.00; stage 4 x 8 / robots (one shared "
                      "table), 50 robots")
    assert default_schedule(big, "tl-cl")[0].schedule == mapped  # not shared: the map's schedule
    tl, _, _ = default_schedule(big, "tl", shared=True)
    assert tl.schedule == (math.ceil(4000 * 5.0), math.ceil(2000 * 5.0 * 8 / 50))  # stage 3, then stage 4
    given, source, _ = default_schedule(big, "tl-cl", (10, 20, 30, 40), shared=True)
    assert (given.schedule, source) == ((10, 20, 30, 40), "--episodes")


def test_the_faithful_configuration_keeps_the_map_schedule_and_no_lifelong_stage():
    big = builtin("big_64")
    for hp, fleet in ((TUNED, True), (TUNED4, True), (FAITHFUL, False)):
        shared, _ = default_table_sharing(big, hp)
        assert shared.shared_table  # 50 robots share one table in every configuration
        assert fleet_schedule(shared) is fleet
    faithful, _ = default_table_sharing(big, FAITHFUL)
    assert default_lifelong_stage(big, faithful)[0].lifelong_episodes == 0
    tuned, _ = default_table_sharing(big, TUNED)
    hp, source = default_lifelong_stage(big, tuned)
    assert hp.lifelong_episodes == 96
    assert source == "default: 300 episodes x 16 / robots (one shared table), 50 robots"
    own, _ = default_table_sharing(big, TUNED, shared_table=False)
    assert not fleet_schedule(own) and default_lifelong_stage(big, own)[0].lifelong_episodes == 300


def test_cli_resolves_the_shortened_schedule(tmp_path):
    lay = tmp_path / "ten.txt"
    lay.write_text("DDDDD.....\nRRRRRRRRRR\n..........\nG........G\n")
    out = str(tmp_path / "p.npz")
    setup = configure(build_parser().parse_args(["train", "--layout", str(lay), "--out", out]))
    mapped, _ = map_schedule((900, 1400, 1800, 1900), setup.layout)
    assert setup.strategy.schedule == (*mapped[:3], math.ceil(mapped[3] * 8 / 10))
    assert setup.schedule_source.endswith("stage 4 x 8 / robots (one shared table), 10 robots")
    faithful = configure(build_parser().parse_args(["train", "--layout", str(lay), "--out", out, "--faithful"]))
    assert faithful.strategy.schedule == mapped and "stage 4 x" not in faithful.schedule_source
    own = configure(build_parser().parse_args(["train", "--layout", str(lay), "--out", out, "--no-shared-table"]))
    assert own.strategy.schedule == mapped
