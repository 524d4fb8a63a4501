"""The simulation and the learner reproduce the recorded golden transitions and Q-tables exactly.

The files in tests/data/golden/ were recorded by `scripts/record_golden.py`
(see its docstring for the cases); re-record them only when a rule is meant
to change, and say so in the commit.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("record_golden", ROOT / "scripts" / "record_golden.py")
assert _spec is not None and _spec.loader is not None
golden = importlib.util.module_from_spec(_spec)
sys.modules["record_golden"] = golden
_spec.loader.exec_module(golden)

CASES = golden.all_cases()


def test_every_case_has_a_file():
    stored = {p.stem for p in golden.GOLDEN.glob("*.npz")}
    assert stored == set(CASES), f"missing or stale golden files: {sorted(stored ^ set(CASES))}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_case(name):
    got = CASES[name]()
    with np.load(golden.GOLDEN / f"{name}.npz") as want:
        assert golden.compare(name, got, want) == []
        if "q_value" in want.files:
            assert np.count_nonzero(golden.dense(want)) == len(want["q_value"])
