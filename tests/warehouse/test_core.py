"""The compiled core: its random numbers are numpy's, and it runs as plain Python too."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warehouse import core

ROOT = Path(__file__).resolve().parents[2]


def _stream(seed: int) -> core.RawStream:
    stream = core.RawStream(np.random.default_rng(seed))
    stream.reserve(200_000)
    return stream


@pytest.mark.parametrize("seed", [0, 7])
def test_integers_uniform_and_choice_are_numpys(seed):
    """Interleaved draws give exactly what a Generator gives, and the Generator continues in step."""
    ref = np.random.default_rng(seed)
    stream = _stream(seed)
    r = stream.rng
    plan = np.random.default_rng(100 + seed)
    for _ in range(400):
        kind = int(plan.integers(4))
        if kind == 0:
            n = int(plan.integers(1, 5000))
            assert core.integers(r.raw, r.st, n) == ref.integers(n)
        elif kind == 1:
            assert core.uniform(r.raw, r.st) == ref.random()
        elif kind == 2:
            pop, size = int(plan.integers(1, 600)), 0
            size = int(plan.integers(0, pop + 1)) if pop < 60 else int(plan.integers(0, 12))
            out = np.empty(size, np.int64)
            core.choice_no_replace(r.raw, r.st, pop, size, out)
            assert out.tolist() == ref.choice(pop, size=size, replace=False).tolist()
        else:
            n = int(plan.integers(1, 9))
            assert [core.integers(r.raw, r.st, n) for _ in range(3)] == ref.integers(n, size=3).tolist()
    stream.sync()
    assert stream.gen.integers(1000, size=5).tolist() == ref.integers(1000, size=5).tolist()
    assert stream.gen.random() == ref.random()


def test_choice_tail_shuffle_branch_is_numpys():
    ref = np.random.default_rng(3)
    stream = _stream(3)
    out = np.empty(400, np.int64)
    core.choice_no_replace(stream.rng.raw, stream.rng.st, 12000, 400, out)
    assert out.tolist() == ref.choice(12000, size=400, replace=False).tolist()


def test_only_pcg64_is_accepted():
    with pytest.raises(TypeError, match="PCG64"):
        core.RawStream(np.random.Generator(np.random.MT19937(0)))


def test_golden_cases_pass_without_the_compiler():
    """NUMBA_DISABLE_JIT=1 runs the same kernels as Python and reproduces the same goldens."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    cmd = [sys.executable, str(ROOT / "scripts" / "record_golden.py"), "--check", "--only", "s3_robots3"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "all golden cases identical" in done.stdout


@pytest.mark.parametrize("seed_seq", [np.random.SeedSequence(0), np.random.SeedSequence(2**70 + 12345),
                                      np.random.SeedSequence(7).spawn(3)[2],
                                      np.random.SeedSequence([1, 2, 3, 4, 5, 6], pool_size=8)])
def test_children_streams_are_numpys_pcg64_of_the_spawned_children(seed_seq):
    # core.child_streams computes the children's raw outputs from their indices (the SeedSequence
    # hashing and PCG64's seeding and steps as compiled code): exactly what numpy draws.
    out = np.zeros((3, 801), np.uint64)
    assert core.child_streams(seed_seq, 5, out)
    assert seed_seq.n_children_spawned == 0  # nothing spawned
    children = seed_seq.spawn(8)
    for e in range(3):
        np.testing.assert_array_equal(out[e], np.random.PCG64(children[5 + e]).random_raw(801))
    # human_streams spawns the children it uses: the next ones.
    gen = np.random.Generator(np.random.PCG64(seed_seq))
    rows = core.human_streams(gen, 2, 2, 200)
    assert seed_seq.n_children_spawned == 10
    for e in range(2):
        child = np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, 8 + e),
                                       pool_size=seed_seq.pool_size)
        np.testing.assert_array_equal(rows[e], np.random.PCG64(child).random_raw(801))
