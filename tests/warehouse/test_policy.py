import io
import json

import numpy as np
import pytest

from curricula.train import train_policy
from warehouse.layout import generate_layout
from warehouse.policy import PolicyError, load_policy, load_policy_bytes


@pytest.fixture(scope="module")
def policy():
    p, _ = train_policy(strategy="tl-cl", episodes=(5, 5, 5, 5), seed=0)
    return p


def test_round_trip_keeps_tables_and_metadata(policy, tmp_path):
    path = tmp_path / "p.npz"
    size = policy.save(path)
    assert size == path.stat().st_size
    back = load_policy(path, policy.layout)
    assert np.array_equal(back.q_tables, policy.q_tables)
    meta = back.metadata
    for key in ("format_version", "layout_text", "layout_sha256", "encoding", "encoding_version",
                "hyperparameters", "strategy", "seed", "stage_success", "created"):
        assert key in meta
    assert meta["strategy"] == "tl-cl" and meta["schedule"] == [5, 5, 5, 5]
    assert len(meta["stage_success"]) == 5  # the four stages and the tuned lifelong stage after them
    assert meta["lifelong_stage"]["episodes"] == 300


def _rewrite(policy, **changes):
    meta = dict(policy.metadata)
    q = changes.pop("q_tables", policy.q_tables)
    meta.update(changes)
    buf = io.BytesIO()
    np.savez(buf, q_tables=q, metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    return buf.getvalue()


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"format_version": 99}, "metadata.format_version"),
        ({"encoding": "pixels"}, "metadata.encoding"),
        ({"layout_sha256": "0" * 64}, "metadata.layout_sha256"),
        ({"q_tables": np.zeros((3, 10, 4))}, "q_tables"),
    ],
)
def test_bad_files_name_the_field(policy, changes, field):
    with pytest.raises(PolicyError) as exc:
        load_policy_bytes(_rewrite(policy, **changes))
    assert exc.value.field == field
    assert str(exc.value).startswith(field)


def test_non_finite_values_are_refused(policy):
    q = policy.q_tables.copy()
    q[0, 0, 0] = np.nan
    with pytest.raises(PolicyError, match="not finite"):
        load_policy_bytes(_rewrite(policy, q_tables=q))


def test_not_a_policy_file():
    with pytest.raises(PolicyError, match="file: not a policy file"):
        load_policy_bytes(b"hello")


def test_other_layout_is_refused(policy):
    with pytest.raises(PolicyError, match="trained on another layout"):
        load_policy_bytes(policy.to_bytes(), generate_layout(25, 25, seed=3))
