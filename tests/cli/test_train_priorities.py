"""`warehouse train --priorities`: recorded in the policy, refused with faithful and with bad weights (nothing written)."""

import pytest

from warehouse.cli import main
from warehouse.policy import load_policy
from warehouse.route import Priorities


def test_priorities_are_recorded_in_the_policy(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "5,5,5,5", "--lifelong-stage", "2", "--priorities", "length=1,safety=0.5",
                 "--min-dist", "2.5", "--obstacles", "4", "--human-weight", "5", "--out", str(out), "--quiet"]) == 0
    assert "priorities length 1, safety 0.5, energy 0 (MinDist 2.5, N 4, human weight 5)" in capsys.readouterr().out
    policy = load_policy(out)
    assert policy.metadata["priorities"] == {"length": 1.0, "safety": 0.5, "energy": 0.0, "min_dist": 2.5,
                                             "obstacles": 4, "human_weight": 5.0}
    assert policy.priorities == Priorities(1.0, 0.5, 0.0, 2.5, 4, 5.0)


@pytest.mark.parametrize(("flag", "field", "printed", "expected"), [
    ("--human-reach", "human_reach", "human reach 6)", Priorities(1.0, 0.5, 0.0, 3.0, 10, 3.0, human_reach=6.0)),
    ("--human-detour", "human_detour", "human detour 6)", Priorities(1.0, 0.5, 0.0, 3.0, 10, 3.0, human_detour=6.0)),
])
def test_a_routing_field_is_recorded_in_the_policy(tmp_path, capsys, flag, field, printed, expected):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "5,5,5,5", "--lifelong-stage", "2", "--priorities", "length=1,safety=0.5",
                 flag, "6", "--out", str(out), "--quiet"]) == 0
    assert f"human weight 3, {printed}" in capsys.readouterr().out
    policy = load_policy(out)
    assert policy.metadata["priorities"][field] == 6.0 and len(policy.metadata["priorities"]) == 7
    assert policy.priorities == expected


def test_a_policy_without_priorities_has_no_key(tmp_path):
    out = tmp_path / "p.npz"
    assert main(["train", "--strategy", "rl", "--episodes", "3", "--out", str(out), "--quiet"]) == 0
    policy = load_policy(out)
    assert "priorities" not in policy.metadata and policy.priorities is None


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--priorities", "length=-1"], "--priorities: length must be >= 0, got -1.0"),
        (["--priorities", "safety=nan"], "--priorities: safety must be a finite number, got nan"),
        (["--priorities", "energy=inf"], "--priorities: energy must be a finite number, got inf"),
        (["--priorities", "speed=1"], "--priorities: unknown priority 'speed'"),
        (["--priorities", "length"], "--priorities: 'length' is not NAME=VALUE"),
        (["--priorities", "length=1", "--min-dist", "0"], "--min-dist: must be a finite number > 0, got 0.0"),
        (["--priorities", "length=1", "--min-dist", "-1"], "--min-dist: must be a finite number > 0, got -1.0"),
        (["--priorities", "length=1", "--obstacles", "0"], "--obstacles: must be an integer >= 1, got 0"),
        (["--priorities", "length=1", "--human-weight", "-3"], "--human-weight: must be >= 0, got -3.0"),
        (["--min-dist", "2"], "--min-dist: only with --priorities"),
        (["--human-reach", "5"], "--human-reach: only with --priorities"),
        (["--priorities", "safety=1", "--human-reach", "2"], "--human-reach: must be a finite number >= min_dist (3)"),
        (["--priorities", "safety=1", "--human-reach", "nan"], "--human-reach: must be a finite number >= min_dist"),
        (["--human-detour", "1.2"], "--human-detour: only with --priorities"),
        (["--priorities", "length=1", "--human-detour", "0.9"], "--human-detour: must be a finite number >= 1"),
        (["--priorities", "length=1", "--human-detour", "inf"], "--human-detour: must be a finite number >= 1"),
        (["--faithful", "--priorities", "length=1"], "--priorities: the faithful configuration keeps the thesis's"),
        (["--config", "faithful", "--priorities", "length=1"], "--priorities: the faithful configuration"),
    ],
)
def test_bad_priority_options_are_refused(tmp_path, capsys, extra, message):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "1,1,1,1", *extra, "--out", str(out), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
