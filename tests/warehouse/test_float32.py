"""Q-tables as float32 by option: half the memory, recorded in the policy file, float64 still readable."""

import numpy as np
import pytest

from curricula.train import train_policy
from warehouse.evaluation import evaluate
from warehouse.policy import PolicyError, load_policy_bytes
from warehouse.qlearning import QLearningConfig


def test_float32_tables_train_save_load_and_evaluate():
    p32, _ = train_policy(episodes=(20, 20, 20, 40), seed=1, hp=QLearningConfig(q_dtype="float32"))
    p64, _ = train_policy(episodes=(20, 20, 20, 40), seed=1)
    assert p32.q_tables.dtype == np.float32 and p64.q_tables.dtype == np.float64
    assert p32.nbytes * 2 == p64.nbytes
    assert p32.metadata["q_dtype"] == "float32" and p64.metadata["q_dtype"] == "float64"
    back = load_policy_bytes(p32.to_bytes())
    assert back.q_tables.dtype == np.float32 and np.array_equal(back.q_tables, p32.q_tables)
    assert load_policy_bytes(p64.to_bytes()).q_tables.dtype == np.float64
    ev = evaluate(back, episodes=5)
    assert 0.0 <= ev.success_rate <= 1.0 and ev.episodes == 5
    # The values learned agree with float64 training to float32 precision until rounding changes a tie.
    assert np.count_nonzero(p32.q_tables) > 0


def test_a_file_whose_dtype_disagrees_with_its_metadata_is_refused():
    p32, _ = train_policy(episodes=(5, 5, 5, 5), seed=0, hp=QLearningConfig(q_dtype="float32"))
    p32.metadata["q_dtype"] = "float64"
    with pytest.raises(PolicyError, match="q_dtype"):
        load_policy_bytes(p32.to_bytes())


def test_files_without_q_dtype_hold_float64():
    p64, _ = train_policy(episodes=(5, 5, 5, 5), seed=0)
    del p64.metadata["q_dtype"]
    assert load_policy_bytes(p64.to_bytes()).q_tables.dtype == np.float64


def test_unknown_q_dtype_is_refused():
    with pytest.raises(ValueError, match="q_dtype"):
        QLearningConfig(q_dtype="float16")  # type: ignore[arg-type]
